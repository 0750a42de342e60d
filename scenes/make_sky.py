#!/usr/bin/env python3
"""Writes an equirectangular sky as a Radiance .hdr, at any size: a sky
gradient, a band of soft clouds and a small sun (2,000× the sky), so that
`--environment` meets a map of the size users light scenes with (2k-8k)
rather than the shipped 128x64 scenes/sky.hdr. BENCHMARKS.md §26 measures
the environment's sampling under a 2048x1024 one.

Usage: python3 scenes/make_sky.py OUT.hdr [--width 2048] [--height 1024]
Standard library only; flat (uncompressed) RGBE scanlines.
"""
import argparse
import math


def rgbe(r, g, b):
    m = max(r, g, b)
    if m < 1e-32:
        return b"\0\0\0\0"
    e = math.frexp(m)[1]
    s = math.ldexp(1.0, -e) * 256
    return bytes([int(r * s), int(g * s), int(b * s), e + 128])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out")
    ap.add_argument("--width", type=int, default=2048)
    ap.add_argument("--height", type=int, default=1024)
    a = ap.parse_args()
    if a.width < 8 or a.height < 4:
        ap.error("the map must be at least 8x4 texels")
    w, h = a.width, a.height
    sun_theta, sun_phi, sun_radius = 0.3, 1.0, 0.02
    out = bytearray(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y %d +X %d\n" % (h, w))
    for y in range(h):
        th = math.pi * (y + 0.5) / h
        for x in range(w):
            ph = 2 * math.pi * (x + 0.5) / w
            sky = max(0.0, math.cos(th)) * 0.6 + 0.05
            cos_d = math.cos(th) * math.cos(sun_theta) + math.sin(th) * math.sin(sun_theta) * math.cos(ph - sun_phi)
            sun = 2000.0 if math.acos(max(-1.0, min(1.0, cos_d))) < sun_radius else 0.0
            cloud = 0.1 * (1 + math.sin(7 * ph) * math.sin(5 * th))
            out += rgbe(sky * 0.6 + cloud + sun, sky * 0.8 + cloud + sun, sky + cloud + sun * 0.9)
    with open(a.out, "wb") as f:
        f.write(out)


if __name__ == "__main__":
    main()
