#!/usr/bin/env python3
"""Writes cornell-box.gltf and cornell-mirror.gltf from the Cornell box data.

Geometry: the Cornell University Program of Computer Graphics measurements
(https://www.graphics.cornell.edu/online/box/data.html), millimetres turned
into metres. The light quad is lowered 0.3 mm below the ceiling so that the
two are not coplanar. Colours are the usual RGB stand-ins for the measured
spectra. Standard library only; run it from anywhere:

    python3 scenes/make_cornell.py
"""
import base64
import json
import math
import os
import struct

MM = 0.001

QUADS = {
    "floor": [(552.8, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 559.2), (549.6, 0.0, 559.2)],
    "ceiling": [(556.0, 548.8, 0.0), (556.0, 548.8, 559.2), (0.0, 548.8, 559.2), (0.0, 548.8, 0.0)],
    "back": [(549.6, 0.0, 559.2), (0.0, 0.0, 559.2), (0.0, 548.8, 559.2), (556.0, 548.8, 559.2)],
    "green": [(0.0, 0.0, 559.2), (0.0, 0.0, 0.0), (0.0, 548.8, 0.0), (0.0, 548.8, 559.2)],
    "red": [(552.8, 0.0, 0.0), (549.6, 0.0, 559.2), (556.0, 548.8, 559.2), (556.0, 548.8, 0.0)],
    "light": [(343.0, 548.5, 227.0), (343.0, 548.5, 332.0), (213.0, 548.5, 332.0), (213.0, 548.5, 227.0)],
}
SHORT = [
    [(130.0, 165.0, 65.0), (82.0, 165.0, 225.0), (240.0, 165.0, 272.0), (290.0, 165.0, 114.0)],
    [(290.0, 0.0, 114.0), (290.0, 165.0, 114.0), (240.0, 165.0, 272.0), (240.0, 0.0, 272.0)],
    [(130.0, 0.0, 65.0), (130.0, 165.0, 65.0), (290.0, 165.0, 114.0), (290.0, 0.0, 114.0)],
    [(82.0, 0.0, 225.0), (82.0, 165.0, 225.0), (130.0, 165.0, 65.0), (130.0, 0.0, 65.0)],
    [(240.0, 0.0, 272.0), (240.0, 165.0, 272.0), (82.0, 165.0, 225.0), (82.0, 0.0, 225.0)],
]
TALL = [
    [(423.0, 330.0, 247.0), (265.0, 330.0, 296.0), (314.0, 330.0, 456.0), (472.0, 330.0, 406.0)],
    [(423.0, 0.0, 247.0), (423.0, 330.0, 247.0), (472.0, 330.0, 406.0), (472.0, 0.0, 406.0)],
    [(472.0, 0.0, 406.0), (472.0, 330.0, 406.0), (314.0, 330.0, 456.0), (314.0, 0.0, 456.0)],
    [(314.0, 0.0, 456.0), (314.0, 330.0, 456.0), (265.0, 330.0, 296.0), (265.0, 0.0, 296.0)],
    [(265.0, 0.0, 296.0), (265.0, 330.0, 296.0), (423.0, 330.0, 247.0), (423.0, 0.0, 247.0)],
]

WHITE = [0.725, 0.71, 0.68, 1.0]
RED = [0.63, 0.065, 0.05, 1.0]
GREEN = [0.14, 0.45, 0.091, 1.0]
LIGHT_RADIANCE = (17.0, 12.0, 4.0)


def quad_tris(q, facing=None):
    """Two CCW triangles; if `facing` is given, wind them so the normal points that way."""
    a, b, c, d = q
    tris = [(a, b, c), (a, c, d)]
    if facing is not None:
        e1 = [b[i] - a[i] for i in range(3)]
        e2 = [c[i] - a[i] for i in range(3)]
        n = (e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0])
        if sum(n[i] * facing[i] for i in range(3)) < 0:
            tris = [(a, c, b), (a, d, c)]
    return tris


def build(mirror):
    meshes = [
        ("floor", [QUADS["floor"]], "white"),
        ("ceiling", [QUADS["ceiling"]], "white"),
        ("back_wall", [QUADS["back"]], "white"),
        ("right_wall", [QUADS["green"]], "green"),
        ("left_wall", [QUADS["red"]], "red"),
        ("short_block", SHORT, "white"),
        ("tall_block", TALL, "mirror" if mirror else "white"),
        ("light", [QUADS["light"]], "light"),
    ]
    # The paper's box is Lambertian: glTF says so with KHR_materials_specular
    # at specularFactor 0 (no dielectric layer over the diffuse base).
    lambert = {"KHR_materials_specular": {"specularFactor": 0.0}}
    mats = {
        "white": {"name": "white", "pbrMetallicRoughness": {"baseColorFactor": WHITE, "metallicFactor": 0.0, "roughnessFactor": 1.0}, "extensions": lambert},
        "red": {"name": "red", "pbrMetallicRoughness": {"baseColorFactor": RED, "metallicFactor": 0.0, "roughnessFactor": 1.0}, "extensions": lambert},
        "green": {"name": "green", "pbrMetallicRoughness": {"baseColorFactor": GREEN, "metallicFactor": 0.0, "roughnessFactor": 1.0}, "extensions": lambert},
        "light": {
            "name": "light",
            "pbrMetallicRoughness": {"baseColorFactor": [0.78, 0.78, 0.78, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0},
            "emissiveFactor": [c / max(LIGHT_RADIANCE) for c in LIGHT_RADIANCE],
            "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": max(LIGHT_RADIANCE)}, **lambert},
        },
        "mirror": {"name": "mirror", "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 1.0, "roughnessFactor": 0.0}},
    }
    used = []
    for _, _, m in meshes:
        if m not in used:
            used.append(m)
    blob = bytearray()
    views, accessors, gl_meshes, nodes = [], [], [], []
    for name, quads, mat in meshes:
        facing = (0.0, -1.0, 0.0) if mat == "light" else None
        verts, idx = [], []
        for q in quads:
            for tri in quad_tris(q, facing):
                for v in tri:
                    p = tuple(round(c * MM, 6) for c in v)
                    if p not in verts:
                        verts.append(p)
                    idx.append(verts.index(p))
        lo = [min(v[i] for v in verts) for i in range(3)]
        hi = [max(v[i] for v in verts) for i in range(3)]
        off = len(blob)
        for v in verts:
            blob += struct.pack("<3f", *v)
        views.append({"buffer": 0, "byteOffset": off, "byteLength": len(blob) - off, "target": 34962})
        accessors.append({"bufferView": len(views) - 1, "componentType": 5126, "count": len(verts), "type": "VEC3", "min": lo, "max": hi})
        off = len(blob)
        for i in idx:
            blob += struct.pack("<H", i)
        while len(blob) % 4:
            blob += b"\0"
        views.append({"buffer": 0, "byteOffset": off, "byteLength": 2 * len(idx), "target": 34963})
        accessors.append({"bufferView": len(views) - 1, "componentType": 5123, "count": len(idx), "type": "SCALAR"})
        gl_meshes.append({"name": name, "primitives": [{"attributes": {"POSITION": len(accessors) - 2}, "indices": len(accessors) - 1, "material": used.index(mat)}]})
        nodes.append({"name": name, "mesh": len(gl_meshes) - 1})
    # Camera at (278, 273, -800) mm looking down +Z: a 180 degree turn about Y,
    # since a glTF camera looks down its local -Z. 35 mm lens, 25 mm film.
    yfov = 2.0 * math.atan(12.5 / 35.0)
    nodes.append({"name": "camera", "camera": 0, "translation": [0.278, 0.273, -0.8], "rotation": [0.0, 1.0, 0.0, 0.0]})
    doc = {
        "asset": {"version": "2.0", "generator": "scenes/make_cornell.py"},
        "extensionsUsed": ["KHR_materials_emissive_strength", "KHR_materials_specular"],
        "scene": 0,
        "scenes": [{"name": "cornell-mirror" if mirror else "cornell-box", "nodes": list(range(len(nodes)))}],
        "nodes": nodes,
        "cameras": [{"name": "camera", "type": "perspective", "perspective": {"yfov": yfov, "znear": 0.01, "zfar": 100.0, "aspectRatio": 1.0}}],
        "meshes": gl_meshes,
        "materials": [mats[m] for m in used],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64," + base64.b64encode(bytes(blob)).decode()}],
    }
    return doc


if __name__ == "__main__":
    here = os.path.dirname(os.path.abspath(__file__))
    for mirror, fname in ((False, "cornell-box.gltf"), (True, "cornell-mirror.gltf")):
        with open(os.path.join(here, fname), "w") as f:
            json.dump(build(mirror), f, indent=1)
            f.write("\n")
        print("wrote", fname)
