#!/usr/bin/env python3
"""Step 10's quantisation tables in one run: what the quantisation-aware fine-tune gives, and
PSNR against bits per weight at equal stored bytes.

Usage: python3 bench/quantise.py [--nif target/ci/nif] [--data ../shared/data] [--out bench-out/q]
                                 [--files hydrogen.vti] [--byte-ratios 100,200,400]
                                 [--bits 32,16,9,8,7,6,5] [--fine-tune 0,500,2000,5000]
Every number comes from `nif compress --json`; the JSON is kept under --out (and read back
instead of rerunning only with --reuse).
"""
import json, os

from nif_run import arguments, run_nif

ap = arguments(nif="target/ci/nif", out="bench-out/q")
ap.add_argument("--files", default="hydrogen.vti")
ap.add_argument("--byte-ratios", default="100,200,400")
ap.add_argument("--bits", default="32,16,9,8,7,6,5")
ap.add_argument("--fine-tune", default="0,500,2000,5000")
ap.add_argument("--ratio", default="50", help="γ of the fine-tune table")
ap.add_argument("--ft-bits", default="6", help="bits of the fine-tune table")
ap.add_argument("--extra", default="", help="more flags for every nif compress")
ap.add_argument("--reuse", action="store_true",
                help="reuse the JSON an earlier run left under --out (off: a stale file from "
                     "another build would be reported as this one's)")
a = ap.parse_args()
os.makedirs(a.out, exist_ok=True)


def compress(src, tag, flags):
    cache = os.path.join(a.out, f"{tag}.json")
    if a.reuse and os.path.exists(cache):
        return json.load(open(cache))
    out = os.path.join(a.out, f"{tag}.nif")
    s = run_nif([a.nif, "compress", src, "-o", out, "--json"] + flags + a.extra.split())
    json.dump(s, open(cache, "w"), indent=1)
    return s


def cell(s):
    if "error" in s:
        return "— (" + s["error"][:60] + ")"
    return f"{s['psnr_db']:.2f}"


for f in a.files.split(","):
    src, _, field = f.partition(":")
    fa = ["--field", field] if field else []
    stem = os.path.splitext(os.path.basename(src))[0]
    path = os.path.join(a.data, src)
    print(f"\n#### {f}: the fine-tune, γ {a.ratio} at {a.ft_bits} bits\n")
    print("| fine-tune steps | PSNR dB | file bytes | seconds |")
    print("|---|---|---|---|")
    base = compress(path, f"{stem}-g{a.ratio}-f32", ["--ratio", a.ratio] + fa)
    print(f"| f32 (no quantisation) | {cell(base)} | {base.get('file_bytes')} | "
          f"{base.get('seconds', 0):.0f} |")
    for ft in a.fine_tune.split(","):
        s = compress(path, f"{stem}-g{a.ratio}-b{a.ft_bits}-ft{ft}",
                     ["--ratio", a.ratio, "--bits", a.ft_bits, "--fine-tune-steps", ft] + fa)
        print(f"| {ft} | {cell(s)} | {s.get('file_bytes')} | {s.get('seconds', 0):.0f} |")
    print(f"\n#### {f}: PSNR dB at equal stored bytes (whole file), by bits per weight\n")
    brs = a.byte_ratios.split(",")
    print("| bits | " + " | ".join(f"byte ratio {r} (params)" for r in brs) + " |")
    print("|---" * (len(brs) + 1) + "|")
    for b in a.bits.split(","):
        cells = []
        for r in brs:
            s = compress(path, f"{stem}-br{r}-b{b}", ["--byte-ratio", r, "--bits", b] + fa)
            cells.append(cell(s) + ("" if "error" in s else
                                    f" ({s['value_parameters']}, {s['byte_ratio']:.0f}×)"))
        print(f"| {b} | " + " | ".join(cells) + " |")
