#!/usr/bin/env python3
"""Writes the feature scenes (self-contained glTF: buffers and PNG images
as data: URIs) and the environment map scenes/sky.hdr. Pure Python.

  textured.gltf      a textured, normal-mapped sphere on a checker floor
                     under a spot and a point light (KHR_lights_punctual)
  materials.gltf     metallic 0/1 x roughness 0..1 spheres under sky.hdr
                     (render with --environment scenes/sky.hdr)
  coated.gltf        clear coats (KHR_materials_clearcoat) over black, red
                     and gold bases, one weighted by a texture over a
                     normal-mapped base; under sky.hdr
  sheen.gltf         fabrics (KHR_materials_sheen): velvet, cloth, a sheen
                     alone over black, a striped sheen texture and a sheen
                     under a clear coat; under sky.hdr
  brushed.gltf       brushed metals (KHR_materials_anisotropy): strength
                     0.5 and 1 along the tangent, one turned 90°, a striped
                     strength texture and a brushed plastic; under sky.hdr
  iridescent.gltf    thin films (KHR_materials_iridescence): 250 and 450 nm
                     over black plastic, half a film, one over steel and
                     one whose thickness follows a gradient texture; under
                     sky.hdr
  dispersion.gltf    three glass spheres (KHR_materials_dispersion 0, 2
                     and 10) over a fine checker under sky.hdr: colour
                     fringes in the refracted checker
  glass.gltf         a glass sphere (transmission + volume) on a checker
                     floor, lit by a small area light: caustics
  features.gltf      vertex colours, an alpha-masked leaf texture, an
                     instanced mesh (EXT_mesh_gpu_instancing), a directional
                     light and a blended (alpha 0.5) pane

Run: python3 scenes/make_features.py
"""
import base64
import json
import math
import os
import struct
import zlib

HERE = os.path.dirname(os.path.abspath(__file__))


def png(width, height, rows):
    """rows: list of bytes, RGBA8 per pixel (row 0 = top)."""
    raw = b"".join(b"\0" + r for r in rows)

    def chunk(kind, data):
        c = struct.pack(">I", len(data)) + kind + data
        return c + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")


def data_uri(mime, data):
    return f"data:{mime};base64," + base64.b64encode(data).decode()


class Doc:
    def __init__(self, name):
        self.blob = bytearray()
        self.d = {
            "asset": {"version": "2.0", "generator": "scenes/make_features.py"},
            "scene": 0,
            "scenes": [{"name": name, "nodes": []}],
            "nodes": [], "meshes": [], "materials": [], "accessors": [], "bufferViews": [],
            "textures": [], "images": [], "samplers": [],
            "extensionsUsed": [],
        }

    def use(self, ext, required=False):
        if ext not in self.d["extensionsUsed"]:
            self.d["extensionsUsed"].append(ext)
        if required:
            self.d.setdefault("extensionsRequired", [])
            if ext not in self.d["extensionsRequired"]:
                self.d["extensionsRequired"].append(ext)

    def accessor(self, values, kind, ctype=5126):
        fmt = {5126: "f", 5125: "I", 5123: "H"}[ctype]
        n = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[kind]
        while len(self.blob) % 4:
            self.blob += b"\0"
        off = len(self.blob)
        flat = [x for v in values for x in (v if n > 1 else [v])]
        self.blob += struct.pack("<%d%s" % (len(flat), fmt), *flat)
        self.d["bufferViews"].append({"buffer": 0, "byteOffset": off, "byteLength": len(self.blob) - off})
        acc = {"bufferView": len(self.d["bufferViews"]) - 1, "componentType": ctype, "count": len(values), "type": kind}
        if kind == "VEC3" and ctype == 5126:
            acc["min"] = [min(v[i] for v in values) for i in range(3)]
            acc["max"] = [max(v[i] for v in values) for i in range(3)]
        self.d["accessors"].append(acc)
        return len(self.d["accessors"]) - 1

    def texture(self, width, height, rows, nearest=False, wrap=10497):
        self.d["images"].append({"uri": data_uri("image/png", png(width, height, rows))})
        self.d["samplers"].append({"magFilter": 9728 if nearest else 9729, "wrapS": wrap, "wrapT": wrap})
        self.d["textures"].append({"source": len(self.d["images"]) - 1, "sampler": len(self.d["samplers"]) - 1})
        return len(self.d["textures"]) - 1

    def material(self, m):
        self.d["materials"].append(m)
        return len(self.d["materials"]) - 1

    def mesh(self, name, prims):
        self.d["meshes"].append({"name": name, "primitives": prims})
        return len(self.d["meshes"]) - 1

    def node(self, n, root=True):
        self.d["nodes"].append(n)
        i = len(self.d["nodes"]) - 1
        if root:
            self.d["scenes"][0]["nodes"].append(i)
        return i

    def primitive(self, mesh, material, extra=None):
        pos, nrm, uv, idx = mesh
        attrs = {"POSITION": self.accessor(pos, "VEC3")}
        if nrm:
            attrs["NORMAL"] = self.accessor(nrm, "VEC3")
        if uv:
            attrs["TEXCOORD_0"] = self.accessor(uv, "VEC2")
        for k, (vals, kind) in (extra or {}).items():
            attrs[k] = self.accessor(vals, kind)
        return {"attributes": attrs, "indices": self.accessor(idx, "SCALAR", 5125), "material": material}

    def camera(self, eye, target, yfov_deg=40.0):
        f = [t - e for t, e in zip(target, eye)]
        self.d["cameras"] = [{"type": "perspective", "perspective": {"yfov": math.radians(yfov_deg), "znear": 0.01, "zfar": 1000.0}}]
        self.node({"name": "Camera", "camera": 0, "translation": list(eye), "rotation": look_rotation(f)})

    def write(self, fname, folder=HERE):
        while len(self.blob) % 4:
            self.blob += b"\0"
        self.d["buffers"] = [{"byteLength": len(self.blob), "uri": data_uri("application/octet-stream", bytes(self.blob))}]
        for k in ("textures", "images", "samplers", "extensionsUsed"):
            if not self.d[k]:
                del self.d[k]
        with open(os.path.join(folder, fname), "w") as f:
            json.dump(self.d, f, separators=(",", ":"))
        print("wrote", fname)


def quat_from_columns(m):
    (m00, m10, m20), (m01, m11, m21), (m02, m12, m22) = m
    tr = m00 + m11 + m22
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        return [(m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s]
    if m00 > m11 and m00 > m22:
        s = math.sqrt(1.0 + m00 - m11 - m22) * 2
        return [0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s]
    if m11 > m22:
        s = math.sqrt(1.0 + m11 - m00 - m22) * 2
        return [(m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s]
    s = math.sqrt(1.0 + m22 - m00 - m11) * 2
    return [(m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s]


def sphere(cx, cy, cz, r, nu=48, nv=24):
    pos, nrm, uv, idx = [], [], [], []
    for j in range(nv + 1):
        v = j / nv
        th = v * math.pi
        for i in range(nu + 1):
            u = i / nu
            ph = u * 2 * math.pi
            n = (math.sin(th) * math.cos(ph), math.cos(th), -math.sin(th) * math.sin(ph))
            pos.append((cx + r * n[0], cy + r * n[1], cz + r * n[2]))
            nrm.append(n)
            uv.append((u, v))
    for j in range(nv):
        for i in range(nu):
            a, b = j * (nu + 1) + i, (j + 1) * (nu + 1) + i
            idx += [a, b, a + 1, a + 1, b, b + 1]
    return pos, nrm, uv, idx


def quad(corners, uv_scale=1.0):
    """corners a, b, c, d counter-clockwise seen from the front."""
    a, b, c, d = corners
    e1 = [b[i] - a[i] for i in range(3)]
    e2 = [d[i] - a[i] for i in range(3)]
    n = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]]
    ln = math.sqrt(sum(x * x for x in n))
    n = [x / ln for x in n]
    uv = [(0, uv_scale), (uv_scale, uv_scale), (uv_scale, 0), (0, 0)]
    return [a, b, c, d], [n] * 4, uv, [0, 1, 2, 0, 2, 3]


def checker(n, cells, c0, c1):
    rows = []
    for y in range(n):
        row = bytearray()
        for x in range(n):
            c = c0 if ((x * cells // n) + (y * cells // n)) % 2 == 0 else c1
            row += bytes(c)
        rows.append(bytes(row))
    return rows


def lambert(color, **kw):
    m = {"pbrMetallicRoughness": {"baseColorFactor": list(color) + [1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0},
         "extensions": {"KHR_materials_specular": {"specularFactor": 0.0}}}
    m.update(kw)
    return m


def textured():
    d = Doc("textured")
    d.use("KHR_lights_punctual")
    d.use("KHR_materials_specular")
    floor_tex = d.texture(64, 64, checker(64, 8, (200, 200, 200, 255), (60, 70, 90, 255)), nearest=True)
    floor = d.material({"name": "Floor", "pbrMetallicRoughness": {"baseColorTexture": {"index": floor_tex}, "metallicFactor": 0.0, "roughnessFactor": 1.0},
                        "extensions": {"KHR_materials_specular": {"specularFactor": 0.0}}})
    # the sphere: a colour texture, bumps in a normal map, and a metallic-roughness map
    n = 128
    base_rows, nrm_rows, mr_rows = [], [], []
    for y in range(n):
        b, nm, mr = bytearray(), bytearray(), bytearray()
        for x in range(n):
            u, v = (x + 0.5) / n, (y + 0.5) / n
            stripe = int(u * 12) % 2
            b += bytes((230, 120, 40, 255) if stripe else (40, 140, 220, 255))
            hx = 0.6 * math.cos(2 * math.pi * 8 * u) * math.sin(2 * math.pi * 4 * v)
            hy = 0.6 * math.sin(2 * math.pi * 8 * u) * math.cos(2 * math.pi * 4 * v)
            ln = math.sqrt(hx * hx + hy * hy + 1)
            nm += bytes((int((hx / ln + 1) * 127.5), int((hy / ln + 1) * 127.5), int((1 / ln + 1) * 127.5), 255))
            mr += bytes((0, int(255 * (0.25 + 0.5 * (1 - stripe))), 255 * stripe, 255))
        base_rows.append(bytes(b)); nrm_rows.append(bytes(nm)); mr_rows.append(bytes(mr))
    t_base = d.texture(n, n, base_rows)
    t_nrm = d.texture(n, n, nrm_rows)
    t_mr = d.texture(n, n, mr_rows)
    ball = d.material({"name": "Ball", "pbrMetallicRoughness": {
        "baseColorTexture": {"index": t_base}, "metallicRoughnessTexture": {"index": t_mr},
        "metallicFactor": 1.0, "roughnessFactor": 1.0}, "normalTexture": {"index": t_nrm, "scale": 1.0}})
    d.node({"name": "Floor", "mesh": d.mesh("Floor", [d.primitive(quad([(-3, 0, 3), (3, 0, 3), (3, 0, -3), (-3, 0, -3)], 2.0), floor)])})
    d.node({"name": "Ball", "mesh": d.mesh("Ball", [d.primitive(sphere(0, 1, 0, 1), ball)])})
    d.d["extensions"] = {"KHR_lights_punctual": {"lights": [
        {"type": "spot", "color": [1.0, 0.95, 0.85], "intensity": 40.0, "spot": {"innerConeAngle": 0.3, "outerConeAngle": 0.6}},
        {"type": "point", "color": [0.6, 0.7, 1.0], "intensity": 6.0},
    ]}}
    # spot at (2, 5, 3) pointing at the ball
    eye, tgt = (2.0, 5.0, 3.0), (0.0, 1.0, 0.0)
    f = [t - e for t, e in zip(tgt, eye)]
    d.node({"name": "Key", "translation": list(eye), "rotation": look_rotation(f), "extensions": {"KHR_lights_punctual": {"light": 0}}})
    d.node({"name": "Fill", "translation": [-3.0, 2.5, 1.0], "extensions": {"KHR_lights_punctual": {"light": 1}}})
    d.camera((0.0, 2.2, 5.5), (0.0, 0.9, 0.0), 40.0)
    d.write("textured.gltf")


def look_rotation(f):
    ln = math.sqrt(sum(c * c for c in f))
    f = [c / ln for c in f]
    r = [-f[2], 0.0, f[0]]
    ln = math.sqrt(sum(c * c for c in r)) or 1.0
    r = [c / ln for c in r]
    u = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]]
    return quat_from_columns([r, u, [-c for c in f]])


def materials():
    d = Doc("materials")
    d.use("KHR_materials_specular")
    grey_floor(d)
    for row, metallic in enumerate((0.0, 1.0)):
        for i, rough in enumerate((0.0, 0.25, 0.5, 0.75, 1.0)):
            color = (0.9, 0.6, 0.2) if metallic else (0.7, 0.1, 0.1)
            m = d.material({"name": f"m{metallic:.0f}-r{rough}", "pbrMetallicRoughness": {
                "baseColorFactor": list(color) + [1.0], "metallicFactor": metallic, "roughnessFactor": rough}})
            x, z = -4.0 + 2.0 * i, -1.2 + 2.4 * row
            d.node({"name": f"Sphere {row} {i}", "mesh": d.mesh(f"s{row}{i}", [d.primitive(sphere(x, 0.8, z, 0.8, 32, 16), m)])})
    d.camera((0.0, 7.5, 14.0), (0.0, 0.4, 0.0), 36.0)
    d.write("materials.gltf")


def grey_floor(d):
    grey = d.material(lambert((0.5, 0.5, 0.5), name="Floor"))
    d.node({"name": "Floor", "mesh": d.mesh("Floor", [d.primitive(quad([(-6, 0, 4), (6, 0, 4), (6, 0, -4), (-6, 0, -4)]), grey)])})


def sphere_row(d, materials, fname, nu=48, nv=24):
    """Five spheres along x on the grey floor, one per (name, material),
    the camera of the layered-material scenes, written to fname."""
    for i, (name, m) in enumerate(materials):
        mat = d.material(m)
        d.node({"name": name, "mesh": d.mesh(name, [d.primitive(sphere(-4.0 + 2.0 * i, 0.8, 0.0, 0.8, nu, nv), mat)])})
    d.camera((0.0, 4.5, 9.0), (0.0, 0.6, 0.0), 36.0)
    d.write(fname)


def coated():
    d = Doc("coated")
    d.use("KHR_materials_specular")
    d.use("KHR_materials_clearcoat")
    grey_floor(d)
    # the last sphere: bumps in the base's normal map (the coat stays
    # smooth: it has no map of its own) and the coat only on stripes
    n = 128
    nrm_rows, coat_rows = [], []
    for y in range(n):
        nm, c = bytearray(), bytearray()
        for x in range(n):
            u, v = (x + 0.5) / n, (y + 0.5) / n
            hx = 0.5 * math.cos(2 * math.pi * 10 * u) * math.sin(2 * math.pi * 5 * v)
            hy = 0.5 * math.sin(2 * math.pi * 10 * u) * math.cos(2 * math.pi * 5 * v)
            ln = math.sqrt(hx * hx + hy * hy + 1)
            nm += bytes((int((hx / ln + 1) * 127.5), int((hy / ln + 1) * 127.5), int((1 / ln + 1) * 127.5), 255))
            c += bytes((255 if int(u * 12) % 2 else 0, 0, 0, 255))
        nrm_rows.append(bytes(nm)); coat_rows.append(bytes(c))
    t_nrm = d.texture(n, n, nrm_rows)
    t_coat = d.texture(n, n, coat_rows)
    plastic = lambda color, rough: {"baseColorFactor": list(color) + [1.0], "metallicFactor": 0.0, "roughnessFactor": rough}
    spheres = [
        ("Black lacquer", plastic((0.02, 0.02, 0.02), 0.5), {"clearcoatFactor": 1.0}, {}),
        ("Satin black", plastic((0.02, 0.02, 0.02), 0.5), {"clearcoatFactor": 1.0, "clearcoatRoughnessFactor": 0.3}, {}),
        ("Red paint", plastic((0.6, 0.03, 0.02), 0.7), {"clearcoatFactor": 1.0, "clearcoatRoughnessFactor": 0.05}, {}),
        ("Coated gold", {"baseColorFactor": [0.9, 0.6, 0.2, 1.0], "metallicFactor": 1.0, "roughnessFactor": 0.6},
         {"clearcoatFactor": 0.8}, {}),
        ("Striped coat", plastic((0.1, 0.25, 0.6), 0.6), {"clearcoatFactor": 1.0, "clearcoatTexture": {"index": t_coat}},
         {"normalTexture": {"index": t_nrm}}),
    ]
    sphere_row(d, [(name, dict({"name": name, "pbrMetallicRoughness": pbr, "extensions": {"KHR_materials_clearcoat": coat}},
                               **extra)) for name, pbr, coat, extra in spheres], "coated.gltf")


def sheen():
    d = Doc("sheen")
    d.use("KHR_materials_sheen")
    d.use("KHR_materials_clearcoat")
    grey_floor(d)
    n = 64
    stripes = [bytes(b for x in range(n) for b in ((255, 255, 255, 255) if int(x / n * 12) % 2 else (40, 40, 40, 255)))
               for _ in range(n)]
    t_stripes = d.texture(n, n, stripes)
    cloth = lambda color, rough: {"baseColorFactor": list(color) + [1.0], "metallicFactor": 0.0, "roughnessFactor": rough}
    spheres = [
        ("Red velvet", cloth((0.25, 0.01, 0.02), 0.9), {"sheenColorFactor": [1.0, 0.35, 0.35], "sheenRoughnessFactor": 0.3}, {}),
        ("Blue cloth", cloth((0.04, 0.08, 0.35), 1.0), {"sheenColorFactor": [0.6, 0.7, 1.0], "sheenRoughnessFactor": 0.7}, {}),
        ("Sheen over black", cloth((0.0, 0.0, 0.0), 1.0), {"sheenColorFactor": [1.0, 1.0, 1.0], "sheenRoughnessFactor": 0.5}, {}),
        ("Striped sheen", cloth((0.05, 0.25, 0.05), 0.8),
         {"sheenColorFactor": [1.0, 1.0, 0.8], "sheenRoughnessFactor": 0.4, "sheenColorTexture": {"index": t_stripes}}, {}),
        ("Coated sheen", cloth((0.3, 0.15, 0.02), 0.8), {"sheenColorFactor": [1.0, 0.8, 0.5], "sheenRoughnessFactor": 0.5},
         {"KHR_materials_clearcoat": {"clearcoatFactor": 1.0, "clearcoatRoughnessFactor": 0.1}}),
    ]
    sphere_row(d, [(name, {"name": name, "pbrMetallicRoughness": pbr, "extensions": dict({"KHR_materials_sheen": sh}, **more)})
                   for name, pbr, sh, more in spheres], "sheen.gltf")


def brushed():
    d = Doc("brushed")
    d.use("KHR_materials_anisotropy")
    grey_floor(d)
    n = 64
    # direction (1, 0) everywhere; strength 1 on every other band of v
    bands = [bytes((255, 128, 255 if int(y / n * 8) % 2 else 0, 255) * n) for y in range(n)]
    t_bands = d.texture(n, n, bands)
    metal = lambda color, rough: {"baseColorFactor": list(color) + [1.0], "metallicFactor": 1.0, "roughnessFactor": rough}
    steel, gold = (0.85, 0.85, 0.88), (0.9, 0.6, 0.2)
    spheres = [
        ("Half brushed", metal(steel, 0.25), {"anisotropyStrength": 0.5}),
        ("Brushed", metal(steel, 0.25), {"anisotropyStrength": 1.0}),
        ("Brushed across", metal(steel, 0.25), {"anisotropyStrength": 1.0, "anisotropyRotation": math.pi / 2}),
        ("Banded gold", metal(gold, 0.2), {"anisotropyStrength": 1.0, "anisotropyTexture": {"index": t_bands}}),
        ("Brushed plastic", {"baseColorFactor": [0.5, 0.05, 0.05, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.2},
         {"anisotropyStrength": 0.8}),
    ]
    sphere_row(d, [(name, {"name": name, "pbrMetallicRoughness": pbr, "extensions": {"KHR_materials_anisotropy": an}})
                   for name, pbr, an in spheres], "brushed.gltf", 64, 32)


def iridescent():
    d = Doc("iridescent")
    d.use("KHR_materials_iridescence")
    grey_floor(d)
    n = 64
    # thickness from the minimum (top, v = 0) to the maximum (bottom)
    ramp = [bytes((255, int(255 * y / (n - 1)), 0, 255) * n) for y in range(n)]
    t_ramp = d.texture(n, n, ramp)
    plastic = lambda color, rough: {"baseColorFactor": list(color) + [1.0], "metallicFactor": 0.0, "roughnessFactor": rough}
    black = plastic((0.01, 0.01, 0.01), 0.15)
    spheres = [
        ("Film 250 nm", black, {"iridescenceFactor": 1.0, "iridescenceThicknessMaximum": 250.0}),
        ("Film 450 nm", black, {"iridescenceFactor": 1.0, "iridescenceThicknessMaximum": 450.0}),
        ("Half a film", black, {"iridescenceFactor": 0.5, "iridescenceThicknessMaximum": 450.0}),
        ("Film on steel", {"baseColorFactor": [0.8, 0.8, 0.82, 1.0], "metallicFactor": 1.0, "roughnessFactor": 0.15},
         {"iridescenceFactor": 1.0, "iridescenceIor": 1.5, "iridescenceThicknessMaximum": 350.0}),
        ("Film gradient", black, {"iridescenceFactor": 1.0, "iridescenceThicknessMinimum": 100.0,
                                  "iridescenceThicknessMaximum": 800.0, "iridescenceThicknessTexture": {"index": t_ramp}}),
    ]
    sphere_row(d, [(name, {"name": name, "pbrMetallicRoughness": pbr, "extensions": {"KHR_materials_iridescence": f}})
                   for name, pbr, f in spheres], "iridescent.gltf")


def glass():
    d = Doc("glass")
    d.use("KHR_materials_transmission")
    d.use("KHR_materials_volume")
    d.use("KHR_materials_ior")
    d.use("KHR_materials_emissive_strength")
    d.use("KHR_materials_specular")
    floor_tex = d.texture(64, 64, checker(64, 8, (220, 220, 220, 255), (120, 40, 40, 255)), nearest=True)
    floor = d.material({"name": "Floor", "pbrMetallicRoughness": {"baseColorTexture": {"index": floor_tex}, "metallicFactor": 0.0, "roughnessFactor": 1.0},
                        "extensions": {"KHR_materials_specular": {"specularFactor": 0.0}}})
    wall = d.material(lambert((0.6, 0.6, 0.6), name="Wall"))
    glass_m = d.material({"name": "Glass", "pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1], "metallicFactor": 0.0, "roughnessFactor": 0.0},
                          "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1.0}, "KHR_materials_ior": {"ior": 1.5},
                                         "KHR_materials_volume": {"thicknessFactor": 1.0, "attenuationColor": [0.8, 0.95, 0.9], "attenuationDistance": 2.0}}})
    lamp = lambert((0.0, 0.0, 0.0), name="Lamp", emissiveFactor=[1.0, 0.9, 0.8])
    lamp["extensions"]["KHR_materials_emissive_strength"] = {"emissiveStrength": 120.0}
    light = d.material(lamp)
    d.node({"name": "Floor", "mesh": d.mesh("Floor", [d.primitive(quad([(-3, 0, 3), (3, 0, 3), (3, 0, -3), (-3, 0, -3)], 3.0), floor)])})
    d.node({"name": "Back", "mesh": d.mesh("Back", [d.primitive(quad([(-3, 0, -3), (3, 0, -3), (3, 4, -3), (-3, 4, -3)]), wall)])})
    d.node({"name": "Glass", "mesh": d.mesh("Glass", [d.primitive(sphere(0, 0.8, 0, 0.8, 64, 32), glass_m)])})
    # a small lamp facing down, up and to the left
    y, s = 3.0, 0.15
    d.node({"name": "Lamp", "mesh": d.mesh("Lamp", [d.primitive(quad([(-1 - s, y, -0.5 - s), (-1 + s, y, -0.5 - s), (-1 + s, y, -0.5 + s), (-1 - s, y, -0.5 + s)]), light)])})
    d.camera((0.0, 2.0, 5.0), (0.0, 0.6, 0.0), 40.0)
    d.write("glass.gltf")


def dispersion():
    d = Doc("dispersion")
    for e in ("KHR_materials_transmission", "KHR_materials_volume", "KHR_materials_dispersion", "KHR_materials_specular"):
        d.use(e)
    floor_tex = d.texture(64, 64, checker(64, 4, (240, 240, 240, 255), (15, 15, 15, 255)), nearest=True)
    floor = d.material({"name": "Floor", "pbrMetallicRoughness": {"baseColorTexture": {"index": floor_tex}, "metallicFactor": 0.0, "roughnessFactor": 1.0},
                        "extensions": {"KHR_materials_specular": {"specularFactor": 0.0}}})
    d.node({"name": "Floor", "mesh": d.mesh("Floor", [d.primitive(quad([(-6, 0, 4), (6, 0, 4), (6, 0, -4), (-6, 0, -4)], 6.0), floor)])})
    for i, disp in enumerate((0.0, 2.0, 10.0)):
        ext = {"KHR_materials_transmission": {"transmissionFactor": 1.0}, "KHR_materials_volume": {"thicknessFactor": 1.0}}
        if disp:
            ext["KHR_materials_dispersion"] = {"dispersion": disp}
        m = d.material({"name": f"Glass dispersion {disp:g}", "pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1], "metallicFactor": 0.0,
                        "roughnessFactor": 0.0}, "extensions": ext})
        d.node({"name": f"Glass {i}", "mesh": d.mesh(f"Glass {i}", [d.primitive(sphere(-2.5 + 2.5 * i, 1.0, 0.0, 1.0, 64, 32), m)])})
    d.camera((0.0, 3.5, 7.5), (0.0, 0.8, 0.0), 36.0)
    d.write("dispersion.gltf")


def features():
    d = Doc("features")
    d.use("KHR_lights_punctual")
    d.use("EXT_mesh_gpu_instancing", required=True)
    d.use("KHR_materials_specular")
    floor = d.material(lambert((0.7, 0.7, 0.7), name="Floor"))
    # vertex colours: a quad with red, green, blue and white corners
    vc = d.material(lambert((1, 1, 1), name="VertexColours"))
    q = quad([(-2.5, 0.01, 1.5), (-0.5, 0.01, 1.5), (-0.5, 0.01, -0.5), (-2.5, 0.01, -0.5)])
    colors = [(1, 0, 0, 1), (0, 1, 0, 1), (0, 0, 1, 1), (1, 1, 1, 1)]
    # an alpha-masked leaf: a disk cut out of a square
    n = 64
    rows = []
    for y in range(n):
        row = bytearray()
        for x in range(n):
            inside = (x - n / 2 + 0.5) ** 2 + (y - n / 2 + 0.5) ** 2 < (n * 0.45) ** 2
            row += bytes((60, 180, 70, 255 if inside else 0))
        rows.append(bytes(row))
    leaf_tex = d.texture(n, n, rows)
    leaf = d.material({"name": "Leaf", "alphaMode": "MASK", "alphaCutoff": 0.5, "doubleSided": True,
                       "pbrMetallicRoughness": {"baseColorTexture": {"index": leaf_tex}, "metallicFactor": 0.0, "roughnessFactor": 1.0},
                       "extensions": {"KHR_materials_specular": {"specularFactor": 0.0}}})
    pane_m = lambert((0.2, 0.3, 1.0), name="Pane", alphaMode="BLEND")
    pane_m["pbrMetallicRoughness"]["baseColorFactor"][3] = 0.5
    pane = d.material(pane_m)
    box = d.material(lambert((0.8, 0.75, 0.6), name="Block"))
    d.node({"name": "Floor", "mesh": d.mesh("Floor", [d.primitive(quad([(-4, 0, 3), (4, 0, 3), (4, 0, -3), (-4, 0, -3)]), floor)])})
    d.node({"name": "Colours", "mesh": d.mesh("Colours", [d.primitive(q, vc, {"COLOR_0": (colors, "VEC4")})])})
    d.node({"name": "Leaf", "mesh": d.mesh("Leaf", [d.primitive(quad([(0.0, 0.2, 0.5), (1.6, 0.2, 0.5), (1.6, 1.8, 0.5), (0.0, 1.8, 0.5)]), leaf)])})
    d.node({"name": "Pane", "mesh": d.mesh("Pane", [d.primitive(quad([(-2.2, 0.0, -1.0), (-0.8, 0.0, -1.0), (-0.8, 1.4, -1.0), (-2.2, 1.4, -1.0)]), pane)])})
    # 9 instanced blocks
    cube = cube_mesh(0.25)
    m = d.mesh("Block", [d.primitive(cube, box)])
    t = [(1.5 + 0.7 * (i % 3), 0.25, -1.8 + 0.7 * (i // 3)) for i in range(9)]
    r = [(0.0, math.sin(0.2 * i), 0.0, math.cos(0.2 * i)) for i in range(9)]
    s = [(1.0, 1.0 + 0.3 * (i % 2), 1.0) for i in range(9)]
    d.node({"name": "Blocks", "mesh": m, "extensions": {"EXT_mesh_gpu_instancing": {"attributes": {
        "TRANSLATION": d.accessor(t, "VEC3"), "ROTATION": d.accessor(r, "VEC4"), "SCALE": d.accessor(s, "VEC3")}}}})
    d.d["extensions"] = {"KHR_lights_punctual": {"lights": [{"type": "directional", "color": [1.0, 0.97, 0.9], "intensity": 3.0}]}}
    d.node({"name": "Sun", "rotation": look_rotation([-0.4, -1.0, -0.5]), "extensions": {"KHR_lights_punctual": {"light": 0}}})
    d.camera((0.0, 4.0, 6.0), (0.0, 0.4, 0.0), 45.0)
    d.write("features.gltf")


def cube_mesh(h):
    faces = [
        [(-h, -h, h), (h, -h, h), (h, h, h), (-h, h, h)], [(h, -h, -h), (-h, -h, -h), (-h, h, -h), (h, h, -h)],
        [(h, -h, h), (h, -h, -h), (h, h, -h), (h, h, h)], [(-h, -h, -h), (-h, -h, h), (-h, h, h), (-h, h, -h)],
        [(-h, h, h), (h, h, h), (h, h, -h), (-h, h, -h)], [(-h, -h, -h), (h, -h, -h), (h, -h, h), (-h, -h, h)],
    ]
    pos, nrm, uv, idx = [], [], [], []
    for f in faces:
        p, nn, u, i = quad(f)
        base = len(pos)
        pos += p; nrm += nn; uv += u; idx += [base + k for k in i]
    return pos, nrm, uv, idx


def sky_hdr(path, w=128, h=64):
    """A small sky: blue gradient, warm horizon, a bright sun (Radiance RGBE, RLE)."""
    sun = (math.radians(40.0), math.radians(35.0))  # azimuth from +X toward -Z, elevation
    sd = (math.cos(sun[1]) * math.cos(sun[0]), math.sin(sun[1]), -math.cos(sun[1]) * math.sin(sun[0]))
    out = bytearray(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n" + f"-Y {h} +X {w}\n".encode())
    for y in range(h):
        theta = math.pi * (y + 0.5) / h
        pix = []
        for x in range(w):
            phi = 2 * math.pi * ((x + 0.5) / w - 0.5)
            dvec = (math.sin(theta) * math.cos(phi), math.cos(theta), math.sin(theta) * math.sin(phi))
            up = dvec[1]
            if up > 0:
                c = (0.25 + 0.4 * (1 - up), 0.45 + 0.35 * (1 - up), 0.9)
            else:
                c = (0.25, 0.22, 0.2)
            cosang = sum(a * b for a, b in zip(dvec, sd))
            if cosang > math.cos(math.radians(3.0)):
                c = (400.0, 360.0, 300.0)
            pix.append(rgbe(c))
        out += bytes((2, 2, w >> 8, w & 255))
        for ch in range(4):
            vals = [p[ch] for p in pix]
            for k in range(0, w, 128):
                part = vals[k:k + 128]
                out += bytes((len(part),)) + bytes(part)
    with open(path, "wb") as f:
        f.write(out)
    print("wrote", os.path.basename(path))


def rgbe(c):
    v = max(c)
    if v < 1e-32:
        return (0, 0, 0, 0)
    m, e = math.frexp(v)
    s = m * 256.0 / v
    return (int(c[0] * s), int(c[1] * s), int(c[2] * s), e + 128)


if __name__ == "__main__":
    textured()
    materials()
    coated()
    sheen()
    brushed()
    iridescent()
    dispersion()
    glass()
    features()
    sky_hdr(os.path.join(HERE, "sky.hdr"))
