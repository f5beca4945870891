#!/usr/bin/env python3
"""A synthetic scalar grid of N³ float32 samples for training-scale measurements: a sum of
random plane waves of several frequencies and Gaussian bumps (detail at several scales, like a
simulation field, not a smooth blob). Written raw (x fastest, little-endian float32), so
`nif compress OUT.raw --dims N,N,N --dtype f32` reads it.

    python3 bench/gen_grid.py N OUT.raw [--seed 0]
"""
import argparse
import array
import math
import random
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("n", type=int)
    ap.add_argument("out")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    rng = random.Random(a.seed)
    waves = []
    for freq in (1.5, 3.0, 6.0, 12.0):
        for _ in range(3):
            d = [rng.gauss(0, 1) for _ in range(3)]
            norm = math.sqrt(sum(x * x for x in d))
            waves.append(([freq * math.pi * x / norm for x in d], rng.uniform(0, 6.3), 1.0 / freq))
    bumps = [([rng.uniform(-0.8, 0.8) for _ in range(3)], rng.uniform(0.05, 0.3),
              rng.uniform(-1.5, 1.5)) for _ in range(12)]
    n = a.n
    axis = [2.0 * i / (n - 1) - 1.0 for i in range(n)]
    with open(a.out, "wb") as f:
        for k in range(n):
            z = axis[k]
            for j in range(n):
                y = axis[j]
                row = array.array("f", [0.0] * n)
                # Per row: the y, z parts of each wave's phase and each bump's distance.
                parts = [(d[1] * y + d[2] * z + ph, d[0], amp) for (d, ph, amp) in waves]
                bparts = [((c[1] - y) ** 2 + (c[2] - z) ** 2, c[0], s, h) for (c, s, h) in bumps]
                for i in range(n):
                    x = axis[i]
                    v = 0.0
                    for (p, dx, amp) in parts:
                        v += amp * math.sin(p + dx * x)
                    for (r2, cx, s, h) in bparts:
                        v += h * math.exp(-(r2 + (cx - x) ** 2) / (2 * s * s))
                    row[i] = v
                if sys.byteorder != "little":
                    row.byteswap()
                row.tofile(f)


if __name__ == "__main__":
    main()
