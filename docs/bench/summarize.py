#!/usr/bin/env python3
"""Summarises sweep CSVs (docs/bench/sweep.sh) as the Markdown tables of
BENCHMARKS.md §5-6. Standard library only.

    python3 docs/bench/summarize.py bench/sweep-box.csv bench/sweep-mirror.csv
"""
import csv
import math
import sys


def rows(path):
    with open(path) as f:
        return [r for r in csv.DictReader(l for l in f if not l.startswith('#'))]


def label(r):
    return r['sampler'] + (f" ({r['variant']})" if r['variant'] else '')


def first_time_to(points, goal):
    """Seconds at which relMSE first reaches `goal`, interpolated log-log
    between sweep points; None if never reached."""
    pts = sorted(points)
    for (t0, e0), (t1, e1) in zip(pts, pts[1:]):
        if e0 <= goal:
            return t0
        if e1 <= goal:
            f = (math.log(goal) - math.log(e0)) / (math.log(e1) - math.log(e0))
            return math.exp(math.log(t0) + f * (math.log(t1) - math.log(t0)))
    if pts and pts[0][1] <= goal:
        return pts[0][0]
    return None


for path in sys.argv[1:]:
    rs = [r for r in rows(path) if r['relmse']]
    scene = rs[0]['scene']
    print(f"\n**{scene}** (`{path.split('/')[-1]}`)\n")
    print("| sampler | spp 16 → achieved | 60 → | 256 → | relMSE @60 | mean/ref @60 (R,G,B) | stuck-black @60 | reaches 1e-2 at | reaches 3e-3 at | lowest relMSE (at spp, s) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for lab in dict.fromkeys(label(r) for r in rs):
        mine = [r for r in rs if label(r) == lab]
        at = {int(r['target_spp']): r for r in mine}
        ach = lambda n: f"{float(at[n]['achieved_spp']):.2f}" if n in at else "–"
        r60 = at.get(60)
        pts = [(float(r['seconds']), float(r['relmse'])) for r in mine]
        t1 = first_time_to(pts, 1e-2)
        t3 = first_time_to(pts, 3e-3)
        best = min(mine, key=lambda r: float(r['relmse']))
        fmt = lambda t: f"{t:.1f} s" if t is not None else "never"
        ratio = ", ".join(f"{float(r60[k]):.4f}" for k in ('mean_ratio_r', 'mean_ratio_g', 'mean_ratio_b')) if r60 else "–"
        print(f"| {lab} | {ach(16)} | {ach(60)} | {ach(256)} | {float(r60['relmse']):.2e} | {ratio} | {r60['stuck_black']} | {fmt(t1)} | {fmt(t3)} | "
              f"{float(best['relmse']):.2e} ({best['target_spp']}, {float(best['seconds']):.1f} s) |" if r60 else f"| {lab} | – |")
