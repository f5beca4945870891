#!/usr/bin/env python3
"""Rate-distortion and SDF tables of `nif compress` on the shared datasets, as Markdown.

Usage: python3 bench/compress_table.py [--nif target/release/nif] [--data ../shared/data] [--out DIR]
Runs `nif compress --json` for hydrogen.vti and disk_out_ref.vtu (Temp) at ratios 25, 50, 100, 200
and for bunny.obj at ratios 50 and 200, and prints one table row per run (parameters, PSNR, max
error, SDF sign accuracy and mean |error|, seconds). Every number comes from the JSON nif prints.
"""
import os, tempfile

from nif_run import arguments, run_nif

ap = arguments(nif="target/release/nif", out=None)
ap.add_argument("--ratios", default="25,50,100,200")
ap.add_argument("--extra", default="", help="extra arguments for every nif compress")
a = ap.parse_args()
out = a.out or tempfile.mkdtemp(prefix="nif-bench-")

def run(src, ratio, field=None):
    path = os.path.join(a.data, src)
    dst = os.path.join(out, f"{os.path.splitext(src)[0]}-{ratio}.nif")
    cmd = [a.nif, "compress", path, "--ratio", str(ratio), "-o", dst, "--json"] + a.extra.split()
    if field:
        cmd += ["--field", field]
    return run_nif(cmd, echo=False)

def fmt(v, f):
    return "—" if v is None else f.format(v)

print("| data | ratio γ asked | value params | domain params | γ achieved | byte ratio | PSNR dB | max abs error | SDF sign accuracy | SDF mean abs error | seconds |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
rows = [("hydrogen.vti", None, r) for r in a.ratios.split(",")] + \
       [("disk_out_ref.vtu", "Temp", r) for r in a.ratios.split(",")] + \
       [("bunny.obj", None, r) for r in ("50", "200")]
for src, field, ratio in rows:
    s = run(src, ratio, field)
    name = src + (f" ({field})" if field else "")
    if "error" in s:
        print(f"| {name} | {ratio} | {s['error']} |", flush=True)
        continue
    psnr = None if s["value_parameters"] == 0 else s["psnr_db"]
    mx = None if s["value_parameters"] == 0 else s["max_abs_error"]
    acc = s.get("sdf_sign_accuracy")
    print(f"| {name} | {ratio} | {s['value_parameters']} | {s['domain_parameters']} | {s['ratio']:.1f} | "
          f"{s['byte_ratio']:.1f} | {fmt(psnr, '{:.2f}')} | {fmt(mx, '{:.4f}')} | "
          f"{fmt(None if acc is None else 100 * acc, '{:.2f} %')} | {fmt(s.get('sdf_mean_abs_error'), '{:.4f}')} | {s['seconds']:.1f} |",
          flush=True)
