#!/usr/bin/env python3
"""Step 10, item 5: does the demo's picture match the analytic scene's smoothness?

Runs `nif demo` with each binary given, renders the exact analytic tangle-cube from the same
camera, and prints per binary: the Fourier L it used, the hit-mask agreement the demo prints, the
colour PSNR of its image against the exact render and the mean |Laplacian| of the grey image on
the surface (the fine grid pattern of a rippling network shows up as a larger value; the exact
scene's is printed beside it).

Usage: python3 bench/demo_smoothness.py [--out bench-out/demo] NIF_BINARY [NIF_BINARY ...]
       e.g. /work/bin/nif-head target/ci/nif
"""
import argparse, json, os, re, subprocess, sys

import numpy as np

from nif_png import read_png


def laplacian(g):
    return np.abs(4 * g[1:-1, 1:-1] - g[:-2, 1:-1] - g[2:, 1:-1] - g[1:-1, :-2] - g[1:-1, 2:])


ap = argparse.ArgumentParser()
ap.add_argument("--out", default="bench-out/demo")
ap.add_argument("nifs", nargs="+")
a = ap.parse_args()
os.makedirs(a.out, exist_ok=True)
exact = os.path.join(a.out, "exact.png")
subprocess.run([a.nifs[-1], "render", "--scene", "tangle", "--backend", "cpu", "--size", "512x512",
                "-o", exact], check=True, capture_output=True)
ref = read_png(exact)
gref = ref.mean(2)
print("| binary | Fourier L | parameters | hit mask agrees | colour PSNR vs exact dB | mean abs Laplacian (exact) |")
print("|---|---|---|---|---|---|")
for i, nif in enumerate(a.nifs):
    img = os.path.join(a.out, f"demo{i}.png")
    r = subprocess.run([nif, "demo", "-o", os.path.join(a.out, f"demo{i}.nif"), "--image", img,
                        "--backend", "cpu"], capture_output=True, text=True, check=True)
    agree = next((l.split("on ")[-1].split(" of")[0] for l in (r.stdout + r.stderr).splitlines()
                  if "hit mask agrees" in l), "?")
    out = r.stdout + r.stderr
    m = re.search(r"Fourier L = (\d+)", out)
    fourier = m.group(1) if m else "10 (fixed)"
    info = subprocess.run([nif, "info", os.path.join(a.out, f"demo{i}.nif"), "--json"],
                          capture_output=True, text=True)
    params = json.loads(info.stdout).get("value_parameters", "?") if info.returncode == 0 else "?"
    im = read_png(img)
    mse = ((im - ref) ** 2).mean()
    g = im.mean(2)
    hits = (gref[1:-1, 1:-1] < 250) & (g[1:-1, 1:-1] < 250)
    print(f"| {nif} | {fourier} | {params} | {agree} | {10 * np.log10(255 ** 2 / mse):.2f} | "
          f"{laplacian(g)[hits].mean():.2f} ({laplacian(gref)[hits].mean():.2f}) |", flush=True)
