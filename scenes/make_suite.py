#!/usr/bin/env python3
"""Writes the sampler suite's scenes: the cases a user's noise comes in,
beside the two Cornell boxes (see suite.txt and README.md here).

- caustic-interior.gltf: a room whose only strong light reaches the diffuse
  surfaces through a mirror wall (lamp -> mirror -> diffuse): rare, bright
  caustic paths spread over the whole image, plus a dim fill light.
- even-noise.gltf: one diffuse plane under a large light, seen straight on:
  every pixel has the same noise, so the adaptive rule must fall back to
  uniform (beta ~ 0) and lose nothing.
- dark-spot.gltf: a dark room with one small, narrow spotlit patch: a bright
  region in a scene that is otherwise lit only indirectly.
- hard-edges.gltf: emissive stripes on a black wall and a fence casting hard
  shadows from a small bright light: the noise is at edges only.

Standard library only; run it from anywhere:  python3 scenes/make_suite.py
"""
import base64
import json
import math
import os
import struct


def lambert(rgb, name):
    return {
        "name": name,
        "pbrMetallicRoughness": {"baseColorFactor": [*rgb, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0},
        "extensions": {"KHR_materials_specular": {"specularFactor": 0.0}},
    }


def emitter(radiance, name):
    peak = max(radiance)
    return {
        "name": name,
        "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.5, 0.5, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0},
        "emissiveFactor": [c / peak for c in radiance],
        "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": peak}, "KHR_materials_specular": {"specularFactor": 0.0}},
    }


MIRROR = {"name": "mirror", "pbrMetallicRoughness": {"baseColorFactor": [0.95, 0.95, 0.95, 1.0], "metallicFactor": 1.0, "roughnessFactor": 0.0}}


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def sub(a, b):
    return tuple(a[i] - b[i] for i in range(3))


def quad(a, b, c, d, facing):
    """Two triangles of the quad a b c d, wound so the normal points along `facing`."""
    n = cross(sub(b, a), sub(c, a))
    if sum(n[i] * facing[i] for i in range(3)) < 0:
        return [(a, c, b), (a, d, c)]
    return [(a, b, c), (a, c, d)]


def cuboid(lo, hi, inward=False):
    """The six faces of an axis-aligned box, normals out (or in, for a room)."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    s = -1.0 if inward else 1.0
    return (
        quad((x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1), (0, -s, 0))
        + quad((x0, y1, z0), (x1, y1, z0), (x1, y1, z1), (x0, y1, z1), (0, s, 0))
        + quad((x0, y0, z0), (x0, y1, z0), (x0, y1, z1), (x0, y0, z1), (-s, 0, 0))
        + quad((x1, y0, z0), (x1, y1, z0), (x1, y1, z1), (x1, y0, z1), (s, 0, 0))
        + quad((x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0), (0, 0, -s))
        + quad((x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1), (0, 0, s))
    )


def look_at(eye, target):
    """The node rotation (quaternion) of a camera at `eye` looking at `target`, +Y up."""
    f = sub(target, eye)
    n = math.sqrt(sum(c * c for c in f))
    f = tuple(c / n for c in f)
    z = tuple(-c for c in f)  # a glTF camera looks down its local -Z
    x = cross((0.0, 1.0, 0.0), z)
    nx = math.sqrt(sum(c * c for c in x))
    x = tuple(c / nx for c in x)
    y = cross(z, x)
    m = [[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]]
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        return [(m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s, 0.25 * s]
    if m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2
        return [0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s, (m[2][1] - m[1][2]) / s]
    if m[1][1] > m[2][2]:
        s = math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2
        return [(m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s, (m[0][2] - m[2][0]) / s]
    s = math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2
    return [(m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s, (m[1][0] - m[0][1]) / s]


def document(name, objects, materials, eye, target, yfov_deg=50.0, lights=None):
    """objects: [(name, triangles, material name)]; one mesh per object."""
    mat_names = list(materials)
    blob = bytearray()
    views, accessors, meshes, nodes = [], [], [], []
    for oname, tris, mat in objects:
        verts = [v for t in tris for v in t]
        lo = [min(v[i] for v in verts) for i in range(3)]
        hi = [max(v[i] for v in verts) for i in range(3)]
        off = len(blob)
        for v in verts:
            blob += struct.pack("<3f", *v)
        views.append({"buffer": 0, "byteOffset": off, "byteLength": len(blob) - off, "target": 34962})
        accessors.append({"bufferView": len(views) - 1, "componentType": 5126, "count": len(verts), "type": "VEC3", "min": lo, "max": hi})
        meshes.append({"name": oname, "primitives": [{"attributes": {"POSITION": len(accessors) - 1}, "material": mat_names.index(mat)}]})
        nodes.append({"name": oname, "mesh": len(meshes) - 1})
    nodes.append({"name": "camera", "camera": 0, "translation": list(eye), "rotation": look_at(eye, target)})
    used = ["KHR_materials_emissive_strength", "KHR_materials_specular"]
    doc = {
        "asset": {"version": "2.0", "generator": "scenes/make_suite.py"},
        "extensionsUsed": used,
        "scene": 0,
        "scenes": [{"name": name, "nodes": list(range(len(nodes)))}],
        "nodes": nodes,
        "cameras": [{"name": "camera", "type": "perspective", "perspective": {"yfov": math.radians(yfov_deg), "znear": 0.01, "zfar": 100.0, "aspectRatio": 1.0}}],
        "meshes": meshes,
        "materials": [materials[m] for m in mat_names],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64," + base64.b64encode(bytes(blob)).decode()}],
    }
    if lights:
        used.append("KHR_lights_punctual")
        doc["extensions"] = {"KHR_lights_punctual": {"lights": [l for l, _, _ in lights]}}
        for i, (_, pos, rot) in enumerate(lights):
            node = {"name": f"light{i}", "translation": list(pos), "extensions": {"KHR_lights_punctual": {"light": i}}}
            if rot is not None:
                node["rotation"] = rot
            nodes.append(node)
            doc["scenes"][0]["nodes"].append(len(nodes) - 1)
    return doc


def caustic_interior():
    # a 4 x 2.5 x 4 m room; the wall at x = 4 is a mirror. The lamp faces the
    # mirror (one-sided emitter), so diffuse surfaces see only its back: its
    # light reaches them only as lamp -> mirror -> diffuse caustics.
    room = cuboid((0, 0, 0), (4, 2.5, 4), inward=True)
    walls = [t for t in room if not all(abs(v[0] - 4) < 1e-9 for v in t)]
    mirror = [t for t in room if all(abs(v[0] - 4) < 1e-9 for v in t)]
    lamp = quad((3.6, 1.4, 1.6), (3.6, 2.2, 1.6), (3.6, 2.2, 2.4), (3.6, 1.4, 2.4), (1, 0, 0))
    lamp_back = cuboid((3.52, 1.38, 1.58), (3.59, 2.22, 2.42))
    fill = quad((1.6, 2.499, 1.6), (2.0, 2.499, 1.6), (2.0, 2.499, 2.0), (1.6, 2.499, 2.0), (0, -1, 0))
    table = cuboid((1.2, 0, 1.4), (2.2, 0.75, 2.6))
    column = cuboid((0.5, 0, 2.9), (0.9, 2.5, 3.3))
    objects = [
        ("walls", walls, "white"),
        ("mirror_wall", mirror, "mirror"),
        ("lamp", lamp, "lamp"),
        ("lamp_housing", lamp_back, "grey"),
        ("fill_light", fill, "fill"),
        ("table", table, "red"),
        ("column", column, "green"),
    ]
    mats = {
        "white": lambert((0.75, 0.74, 0.72), "white"),
        "mirror": MIRROR,
        "lamp": emitter((12.0, 10.4, 8.0), "lamp"),
        "grey": lambert((0.3, 0.3, 0.3), "grey"),
        "fill": emitter((2.0, 2.0, 2.3), "fill"),
        "red": lambert((0.6, 0.12, 0.08), "red"),
        "green": lambert((0.15, 0.45, 0.12), "green"),
    }
    return document("caustic-interior", objects, mats, eye=(0.3, 1.3, 0.3), target=(3.2, 1.1, 2.6), yfov_deg=65.0)


def even_noise():
    # a plane filling the view under a larger light: the same noise everywhere
    plane = quad((-3, 0, -3), (3, 0, -3), (3, 0, 3), (-3, 0, 3), (0, 1, 0))
    light = quad((-4, 1.5, -4), (4, 1.5, -4), (4, 1.5, 4), (-4, 1.5, 4), (0, -1, 0))
    mats = {"grey": lambert((0.5, 0.5, 0.5), "grey"), "light": emitter((1.0, 1.0, 1.0), "light")}
    return document("even-noise", [("floor", plane, "grey"), ("light", light, "light")], mats, eye=(0.0, 1.2, 0.0001), target=(0.0, 0.0, 0.0), yfov_deg=60.0)


def dark_spot():
    # a dark room lit by one narrow spot: a small bright patch, the rest
    # lit only by what that patch bounces
    room = cuboid((0, 0, 0), (5, 3, 5), inward=True)
    block = cuboid((2.9, 0, 2.0), (3.5, 0.6, 2.6))
    mats = {"dark": lambert((0.12, 0.12, 0.12), "dark"), "pale": lambert((0.8, 0.78, 0.7), "pale")}
    # the spot points straight down (a light looks down its local -Z: rotate -90 deg about X)
    down = [-math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)]
    spot = {"type": "spot", "color": [1.0, 0.95, 0.85], "intensity": 40.0, "spot": {"innerConeAngle": 0.12, "outerConeAngle": 0.16}}
    return document(
        "dark-spot",
        [("room", room, "dark"), ("block", block, "pale")],
        mats,
        eye=(0.5, 1.8, 0.5),
        target=(3.0, 0.3, 2.5),
        yfov_deg=55.0,
        lights=[(spot, (3.2, 2.9, 2.3), down)],
    )


def hard_edges():
    # emissive stripes on a black wall and a fence under a small bright light
    objects = [("floor", quad((-3, 0, -1), (3, 0, -1), (3, 0, 4), (-3, 0, 4), (0, 1, 0)), "floor"),
               ("wall", quad((-3, 0, 4), (3, 0, 4), (3, 3, 4), (-3, 3, 4), (0, 0, -1)), "black")]
    for i in range(7):
        x = -2.1 + 0.7 * i
        objects.append((f"stripe{i}", quad((x, 0.8, 3.99), (x + 0.25, 0.8, 3.99), (x + 0.25, 2.6, 3.99), (x, 2.6, 3.99), (0, 0, -1)), "stripe"))
    for i in range(6):
        x = -1.5 + 0.55 * i
        objects.append((f"picket{i}", cuboid((x, 0, 1.4), (x + 0.12, 1.1, 1.52)), "white"))
    objects.append(("sun", quad((-0.1, 3.0, -0.6), (0.1, 3.0, -0.6), (0.1, 3.0, -0.4), (-0.1, 3.0, -0.4), (0, -1, 0)), "sun"))
    mats = {
        "floor": lambert((0.6, 0.6, 0.6), "floor"),
        "black": lambert((0.02, 0.02, 0.02), "black"),
        "stripe": emitter((6.0, 6.0, 6.0), "stripe"),
        "white": lambert((0.8, 0.8, 0.8), "white"),
        "sun": emitter((800.0, 760.0, 700.0), "sun"),
    }
    return document("hard-edges", objects, mats, eye=(0.0, 1.6, -2.5), target=(0.0, 0.9, 3.0), yfov_deg=55.0)


if __name__ == "__main__":
    here = os.path.dirname(os.path.abspath(__file__))
    for fname, build in (
        ("caustic-interior.gltf", caustic_interior),
        ("even-noise.gltf", even_noise),
        ("dark-spot.gltf", dark_spot),
        ("hard-edges.gltf", hard_edges),
    ):
        with open(os.path.join(here, fname), "w") as f:
            json.dump(build(), f, indent=1)
            f.write("\n")
        print("wrote", fname)
