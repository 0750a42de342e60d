#!/usr/bin/env python3
"""Writes held-out scenes for checking a sampler on scenes it was not
developed on: each seed gives a different random scene, and a suite.txt
beside them, so that `coordinator sweep --suite OUT` measures the sampler
against uniform there (docs/bench/holdout.sh does both).

A scene is a room (or, one time in three, an open floor under
scenes/sky.hdr) holding 3-8 boxes and spheres whose materials are drawn
from what glTF files use: Lambert, checker-textured Lambert, glossy
dielectric, rough and polished metal, glass. Its lights are 1-3 of: a
ceiling panel (an emitter of random size), a point light, a spot; the
camera stands near a wall and looks across the scene.

The point is that nobody chose these scenes: a sampler's defaults are tuned
on nothing here, and a change to them should be checked on seeds never used
before (BENCHMARKS.md says which seeds each session used).

Usage: python3 scenes/make_holdout.py OUT_DIR SEED [SEED ...]
Standard library only (shares make_features.py's glTF writer).
"""
import math
import os
import random
import shutil
import sys

from make_features import HERE, Doc, checker, lambert, look_rotation, quad, sphere


def box(lo, hi):
    """An axis-aligned box as (positions, normals, uvs, indices), faces out."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    faces = [
        [(x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)],  # +z
        [(x1, y0, z0), (x0, y0, z0), (x0, y1, z0), (x1, y1, z0)],  # -z
        [(x1, y0, z1), (x1, y0, z0), (x1, y1, z0), (x1, y1, z1)],  # +x
        [(x0, y0, z0), (x0, y0, z1), (x0, y1, z1), (x0, y1, z0)],  # -x
        [(x0, y1, z1), (x1, y1, z1), (x1, y1, z0), (x0, y1, z0)],  # +y
        [(x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)],  # -y
    ]
    return merge([quad(f) for f in faces])


def merge(meshes):
    pos, nrm, uv, idx = [], [], [], []
    for p, n, u, i in meshes:
        base = len(pos)
        pos += p
        nrm += n
        uv += u
        idx += [base + k for k in i]
    return pos, nrm, uv, idx


def random_material(d, r, name):
    """One of the materials real glTF files carry, with random parameters."""
    colour = [r.uniform(0.05, 0.9) for _ in range(3)]
    kind = r.choices(["lambert", "checker", "plastic", "metal", "glass"], weights=[4, 1, 2, 2, 1])[0]
    if kind == "lambert":
        return d.material(lambert(colour, name=name)), kind
    if kind == "checker":
        a = tuple(int(255 * r.uniform(0.1, 0.9)) for _ in range(3)) + (255,)
        b = tuple(int(255 * r.uniform(0.1, 0.9)) for _ in range(3)) + (255,)
        t = d.texture(32, 32, checker(32, r.choice([2, 4, 8]), a, b), nearest=r.random() < 0.5)
        m = lambert((1.0, 1.0, 1.0), name=name)
        m["pbrMetallicRoughness"]["baseColorTexture"] = {"index": t}
        return d.material(m), kind
    if kind == "plastic":
        rough = r.uniform(0.05, 0.6)
        return d.material({"name": name, "pbrMetallicRoughness": {"baseColorFactor": colour + [1.0], "metallicFactor": 0.0, "roughnessFactor": rough}}), kind
    if kind == "metal":
        rough = r.choice([0.0, r.uniform(0.05, 0.5)])
        return d.material({"name": name, "pbrMetallicRoughness": {"baseColorFactor": colour + [1.0], "metallicFactor": 1.0, "roughnessFactor": rough}}), kind
    d.use("KHR_materials_transmission")
    d.use("KHR_materials_ior")
    return d.material({"name": name, "pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1], "metallicFactor": 0.0, "roughnessFactor": 0.0},
                       "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1.0}, "KHR_materials_ior": {"ior": r.uniform(1.3, 1.7)}}}), kind


def scene(seed):
    """The scene of `seed` and the render flags it needs."""
    r = random.Random(seed)
    d = Doc(f"holdout-{seed}")
    d.use("KHR_materials_specular")
    d.use("KHR_materials_emissive_strength")
    open_air = r.random() < 1 / 3
    w, h, depth = r.uniform(4, 8), r.uniform(2.5, 4), r.uniform(4, 8)
    kinds = []
    if open_air:
        floor = d.material(lambert([r.uniform(0.2, 0.7)] * 3, name="Ground"))
        s = 3 * max(w, depth)
        d.node({"name": "Ground", "mesh": d.mesh("Ground", [d.primitive(quad([(-s, 0, s), (s, 0, s), (s, 0, -s), (-s, 0, -s)]), floor)])})
    else:
        # the room's six walls, each its own diffuse colour, seen from inside
        walls = [
            ("Floor", [(0, 0, 0), (w, 0, 0), (w, 0, depth), (0, 0, depth)]),
            ("Ceiling", [(0, h, 0), (0, h, depth), (w, h, depth), (w, h, 0)]),
            ("Back", [(0, 0, depth), (w, 0, depth), (w, h, depth), (0, h, depth)]),
            ("Front", [(0, 0, 0), (0, h, 0), (w, h, 0), (w, 0, 0)]),
            ("Left", [(0, 0, 0), (0, 0, depth), (0, h, depth), (0, h, 0)]),
            ("Right", [(w, 0, 0), (w, h, 0), (w, h, depth), (w, 0, depth)]),
        ]
        for name, corners in walls:
            m = d.material(lambert([r.uniform(0.15, 0.85) for _ in range(3)], name=name))
            d.node({"name": name, "mesh": d.mesh(name, [d.primitive(quad(corners), m)])})
    for i in range(r.randint(3, 8)):
        m, kind = random_material(d, r, f"Object{i}")
        kinds.append(kind)
        x, z = r.uniform(0.15 * w, 0.85 * w), r.uniform(0.3 * depth, 0.9 * depth)
        if r.random() < 0.5:
            rad = r.uniform(0.2, 0.7)
            mesh = sphere(x, rad, z, rad, 32, 16)
        else:
            sx, sy, sz = r.uniform(0.2, 0.8), r.uniform(0.2, 1.6), r.uniform(0.2, 0.8)
            mesh = box((x - sx, 0, z - sz), (x + sx, sy, z + sz))
        d.node({"name": f"Object{i}", "mesh": d.mesh(f"Object{i}", [d.primitive(mesh, m)])})
    lights, panels = [], 0
    for i in range(r.randint(1, 3)):
        kind = r.choice(["panel", "point", "spot"])
        colour = [r.uniform(0.6, 1.0) for _ in range(3)]
        x, z = r.uniform(0.2 * w, 0.8 * w), r.uniform(0.2 * depth, 0.8 * depth)
        y = h - 0.001 if not open_air else r.uniform(2.5, 4.0)
        if kind == "panel":
            # the same power whatever its size: small panels are bright
            half = r.uniform(0.05, 0.8)
            strength = r.uniform(4, 12) / (half * half)
            m = lambert((0.0, 0.0, 0.0), name=f"Panel{i}", emissiveFactor=colour)
            m["extensions"]["KHR_materials_emissive_strength"] = {"emissiveStrength": strength}
            corners = [(x - half, y, z - half), (x + half, y, z - half), (x + half, y, z + half), (x - half, y, z + half)]  # faces down
            d.node({"name": f"Panel{i}", "mesh": d.mesh(f"Panel{i}", [d.primitive(quad(corners), d.material(m))])})
            panels += 1
        else:
            light = {"type": kind, "color": colour, "intensity": r.uniform(10, 60)}
            node = {"name": f"Light{i}", "translation": [x, y - 0.2, z], "extensions": {"KHR_lights_punctual": {"light": len(lights)}}}
            if kind == "spot":
                outer = r.uniform(0.2, 0.8)
                light["spot"] = {"innerConeAngle": outer * r.uniform(0.3, 0.9), "outerConeAngle": outer}
                target = (r.uniform(0.2 * w, 0.8 * w), 0.0, r.uniform(0.3 * depth, 0.9 * depth))
                node["rotation"] = look_rotation([t - p for t, p in zip(target, node["translation"])])
            lights.append(light)
            d.node(node)
    if lights:
        d.use("KHR_lights_punctual")
        d.d["extensions"] = {"KHR_lights_punctual": {"lights": lights}}
    eye = (r.uniform(0.2 * w, 0.8 * w), r.uniform(0.8, min(2.0, h - 0.3)), r.uniform(0.2, 0.6))
    target = (r.uniform(0.3 * w, 0.7 * w), r.uniform(0.2, 1.0), r.uniform(0.5 * depth, 0.9 * depth))
    d.camera(eye, target, r.uniform(40, 70))
    flags = "--environment sky.hdr" if open_air else ""
    summary = f"{'open' if open_air else 'room'}, {len(kinds)} objects ({', '.join(kinds)}), {panels} panels, {len(lights)} punctual"
    return d, flags, summary


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    out = sys.argv[1]
    try:
        seeds = [int(s) for s in sys.argv[2:]]
    except ValueError:
        sys.exit(f"seeds must be integers: {' '.join(sys.argv[2:])}")
    os.makedirs(out, exist_ok=True)
    shutil.copy(os.path.join(HERE, "sky.hdr"), os.path.join(out, "sky.hdr"))
    lines = ["# held-out scenes (scenes/make_holdout.py); one per seed"]
    for seed in seeds:
        d, flags, summary = scene(seed)
        name = f"holdout-{seed}.gltf"
        d.write(name, folder=out)
        lines.append(f"{name} {flags}".rstrip() + f"   # {summary}")
    with open(os.path.join(out, "suite.txt"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
