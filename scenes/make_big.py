#!/usr/bin/env python3
"""Writes a big scene for the scaling benchmark (BENCHMARKS.md, "Big
scenes"): a displaced terrain of GRID x GRID quads plus ROCKS scattered
rocks (faceted spheres), lit by one area light, as a self-contained GLB.
The default is 2 x 1024^2 + 600 x 512 = 2.4 M triangles (about 50 MB), so it
is generated, not shipped. The rocks are written out, not instanced, so that
every renderer that reads plain glTF (the Mitsuba oracle's loader included)
sees the same triangles; materials are Lambertian (KHR_materials_specular
0). With --instanced the rocks are one mesh placed ROCKS times through
EXT_mesh_gpu_instancing instead (a tiny file, with other placements than
the written-out rocks; --instanced --written-out writes those placements
out as triangles, the same scene for a loader without instancing). Standard
library only:

    python3 scenes/make_big.py /tmp/big.glb [--grid 1024] [--rocks 600] [--instanced]
"""
import argparse
import json
import math
import random
import struct


def terrain_height(x, z):
    # a few octaves of sines: hills, ridges and fine bumps, all deterministic
    h = 0.0
    for i, (f, a) in enumerate(((0.35, 1.2), (0.9, 0.45), (2.3, 0.18), (6.1, 0.05), (15.0, 0.015))):
        h += a * math.sin(f * x + 1.3 * i) * math.cos(f * 0.8 * z + 0.7 * i)
    return h


def rock(cx, cy, cz, r, rng, bands=16):
    """A faceted sphere of 2 * bands * bands triangles, its radius jittered."""
    rows, tris = [], []
    for i in range(bands + 1):
        th = math.pi * i / bands
        row = []
        for j in range(bands):
            ph = 2 * math.pi * j / bands
            rr = r * (0.8 + 0.4 * rng.random()) if 0 < i < bands else r
            row.append((cx + rr * math.sin(th) * math.cos(ph), cy + rr * math.cos(th) * 0.7, cz + rr * math.sin(th) * math.sin(ph)))
        rows.append(row)
    for i in range(bands):
        for j in range(bands):
            a, b = rows[i][j], rows[i][(j + 1) % bands]
            c, d = rows[i + 1][j], rows[i + 1][(j + 1) % bands]
            tris += [(a, c, b), (b, c, d)]
    return tris


class Positions:
    """float32 VEC3 data and its exact bounds (glTF's accessor min/max)."""

    def __init__(self):
        self.data = bytearray()
        self.count = 0
        self.lo = [math.inf] * 3
        self.hi = [-math.inf] * 3

    def add(self, p):
        packed = struct.pack("<3f", *p)
        q = struct.unpack("<3f", packed)
        for k in range(3):
            self.lo[k] = min(self.lo[k], q[k])
            self.hi[k] = max(self.hi[k], q[k])
        self.data += packed
        self.count += 1

    def accessor(self, view):
        return {"bufferView": view, "componentType": 5126, "count": self.count, "type": "VEC3", "min": self.lo, "max": self.hi}


def build(grid, rocks, instanced=False, size=20.0, written_out=False):
    terrain = Positions()
    indices = bytearray()
    # terrain: (grid + 1)^2 shared vertices, 2 grid^2 triangles
    step = size / grid
    for i in range(grid + 1):
        z = -size / 2 + i * step
        for j in range(grid + 1):
            x = -size / 2 + j * step
            terrain.add((x, terrain_height(x, z), z))
    w = grid + 1
    for i in range(grid):
        for j in range(grid):
            a, b, c, d = i * w + j, i * w + j + 1, (i + 1) * w + j, (i + 1) * w + j + 1
            indices += struct.pack("<6I", a, c, b, b, c, d)
    # rocks: unshared vertices, one primitive
    rng = random.Random(7)
    rocks_pos = Positions()
    translation, scale = Positions(), Positions()
    placements = []
    for _ in range(rocks):
        x, z = rng.uniform(-size / 2.5, size / 2.5), rng.uniform(-size / 2.5, size / 2.5)
        r = rng.uniform(0.1, 0.45)
        y = terrain_height(x, z) + 0.3 * r
        if instanced:
            translation.add((x, y, z))
            scale.add((r, r, r))
            placements.append((x, y, z, r))
        else:
            for t in rock(x, y, z, r, rng):
                for p in t:
                    rocks_pos.add(p)
    if instanced:
        # one unit rock; each instance translates and scales it
        unit = [p for t in rock(0.0, 0.0, 0.0, 1.0, rng) for p in t]
        if written_out:
            # the same placements written out: the oracle's loader sees them
            for x, y, z, r in placements:
                for p in unit:
                    rocks_pos.add((x + r * p[0], y + r * p[1], z + r * p[2]))
            instanced = False
        else:
            for p in unit:
                rocks_pos.add(p)
    light = [(-3.0, 12.0, -3.0), (3.0, 12.0, -3.0), (3.0, 12.0, 3.0), (-3.0, 12.0, 3.0)]
    light_pos = Positions()
    for p in (light[0], light[1], light[2], light[0], light[2], light[3]):
        light_pos.add(p)
    blob = bytes(terrain.data) + bytes(indices) + bytes(rocks_pos.data) + bytes(light_pos.data)
    o_inst = len(blob)
    if instanced:
        blob += bytes(translation.data) + bytes(scale.data)
    o_idx = len(terrain.data)
    o_rock = o_idx + len(indices)
    o_light = o_rock + len(rocks_pos.data)
    views = [
        {"buffer": 0, "byteOffset": 0, "byteLength": len(terrain.data), "target": 34962},
        {"buffer": 0, "byteOffset": o_idx, "byteLength": len(indices), "target": 34963},
        {"buffer": 0, "byteOffset": o_rock, "byteLength": len(rocks_pos.data), "target": 34962},
        {"buffer": 0, "byteOffset": o_light, "byteLength": len(light_pos.data), "target": 34962},
    ]
    accessors = [
        terrain.accessor(0),
        {"bufferView": 1, "componentType": 5125, "count": 6 * grid * grid, "type": "SCALAR"},
        rocks_pos.accessor(2),
        light_pos.accessor(3),
    ]
    rock_node = {"name": "rocks", "mesh": 1}
    if instanced:
        views += [
            {"buffer": 0, "byteOffset": o_inst, "byteLength": len(translation.data)},
            {"buffer": 0, "byteOffset": o_inst + len(translation.data), "byteLength": len(scale.data)},
        ]
        accessors += [translation.accessor(4), scale.accessor(5)]
        rock_node["extensions"] = {"EXT_mesh_gpu_instancing": {"attributes": {"TRANSLATION": 4, "SCALE": 5}}}
    lambert = {"KHR_materials_specular": {"specularFactor": 0.0}}
    materials = [
        {"name": "ground", "pbrMetallicRoughness": {"baseColorFactor": [0.45, 0.4, 0.3, 1], "metallicFactor": 0, "roughnessFactor": 1}, "extensions": lambert},
        {"name": "rock", "pbrMetallicRoughness": {"baseColorFactor": [0.6, 0.6, 0.62, 1], "metallicFactor": 0, "roughnessFactor": 1}, "extensions": lambert},
        {
            "name": "light",
            "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.5, 0.5, 1], "metallicFactor": 0, "roughnessFactor": 1},
            "emissiveFactor": [1.0, 0.95, 0.85],
            "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 12.0}, **lambert},
        },
    ]
    meshes = [
        {"name": "terrain", "primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0}]},
        {"name": "rocks", "primitives": [{"attributes": {"POSITION": 2}, "material": 1}]},
        {"name": "light", "primitives": [{"attributes": {"POSITION": 3}, "material": 2}]},
    ]
    # the camera at (0, 6, 14) looking at the origin, tilted down by atan(6/14)
    pitch = -math.atan2(6.0, 14.0)
    nodes = [
        {"name": "terrain", "mesh": 0},
        rock_node,
        {"name": "light", "mesh": 2},
        {"name": "camera", "camera": 0, "translation": [0.0, 6.0, 14.0], "rotation": [math.sin(pitch / 2), 0.0, 0.0, math.cos(pitch / 2)]},
    ]
    doc = {
        "asset": {"version": "2.0", "generator": "scenes/make_big.py"},
        "extensionsUsed": ["KHR_materials_emissive_strength", "KHR_materials_specular"] + (["EXT_mesh_gpu_instancing"] if instanced else []),
        "scene": 0,
        "scenes": [{"name": "big", "nodes": [0, 1, 2, 3]}],
        "nodes": nodes,
        "cameras": [{"type": "perspective", "perspective": {"yfov": math.radians(45), "znear": 0.05, "zfar": 200.0, "aspectRatio": 1.0}}],
        "meshes": meshes,
        "materials": materials,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
    }
    triangles = 2 * grid * grid + rocks_pos.count // 3 * (rocks if instanced else 1) + 2
    return doc, blob, triangles


def write_glb(path, doc, blob):
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    blob += b"\0" * (-len(blob) % 4)
    total = 12 + 8 + len(js) + 8 + len(blob)
    with open(path, "wb") as f:
        f.write(struct.pack("<3I", 0x46546C67, 2, total))
        f.write(struct.pack("<2I", len(js), 0x4E4F534A) + js)
        f.write(struct.pack("<2I", len(blob), 0x004E4942) + blob)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--grid", type=int, default=1024)
    ap.add_argument("--rocks", type=int, default=600)
    ap.add_argument("--instanced", action="store_true", help="one rock mesh, placed by EXT_mesh_gpu_instancing")
    ap.add_argument("--written-out", action="store_true",
                    help="with --instanced: the same placements written out as triangles (for the oracle)")
    a = ap.parse_args()
    doc, blob, n = build(a.grid, a.rocks, a.instanced, written_out=a.written_out)
    write_glb(a.out, doc, blob)
    print(f"wrote {a.out}: {n} triangles, {len(blob) / 1e6:.1f} MB of buffers")
