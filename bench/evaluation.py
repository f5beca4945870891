#!/usr/bin/env python3
"""Issue #6's tables and charts in one run: nif against SZ3, ZFP, SPERR and TTHRESH at the same
ratios, speed against accuracy for every marching mode, and the domain baselines.

Usage: python3 bench/evaluation.py [--nif target/release/nif] [--data ../shared/data]
                                   [--out bench-out] [--ratios 25,50,100,200] [--charts docs]
Needs a nif built with `--features baselines`. For every dataset and ratio it runs
`nif compress --json`, then `nif eval --json --modes baseline,adaptive,lod,combined` (plus
`--domain-baselines` where the domain is a mesh), and once per dataset `nif baselines --json`.
It prints three Markdown tables and draws `nif chart psnr` and `nif chart cost` per dataset into
--charts. Every number comes from the JSON nif prints; all of it is kept under --out.
"""
import json, os

from nif_run import arguments, run_nif

ap = arguments(nif="target/release/nif", out="bench-out")
ap.add_argument("--ratios", default="25,50,100,200")
ap.add_argument("--charts", default="docs")
ap.add_argument("--datasets", default="hydrogen.vti,neghip.vti,disk_out_ref.vtu:Temp")
ap.add_argument("--eval-size", default="256x256")
ap.add_argument("--cameras", default="4")
ap.add_argument("--fresh", action="store_true", help="ignore results saved under --out")
a = ap.parse_args()
os.makedirs(a.out, exist_ok=True)
os.makedirs(a.charts, exist_ok=True)
ratios = a.ratios.split(",")


def run(cmd, cache=None, parse=True):
    """Runs nif; its JSON, or {"error": last line}. With `cache`, a saved result is reused."""
    if cache and os.path.exists(os.path.join(a.out, cache)) and not a.fresh:
        with open(os.path.join(a.out, cache)) as f:
            return json.load(f)
    return run_nif(cmd, parse)


def save(name, obj):
    with open(os.path.join(a.out, name), "w") as f:
        json.dump(obj, f, indent=1)
    return os.path.join(a.out, name)


def f(v, fmt):
    return "—" if v is None else fmt.format(v)


rd_rows, cost_rows, domain_rows = [], [], []
for spec in a.datasets.split(","):
    src, _, field = spec.partition(":")
    stem = os.path.splitext(src)[0]
    path = os.path.join(a.data, src)
    fa = ["--field", field] if field else []
    base = run([a.nif, "baselines", path, "--ratios", a.ratios, "--json"] + fa,
               cache=f"{stem}-baselines.json")
    base_file = save(f"{stem}-baselines.json", base)
    ours, evals = {}, []
    for g in ratios:
        out = os.path.join(a.out, f"{stem}-{g}.nif")
        s = run([a.nif, "compress", path, "--ratio", g, "-o", out, "--json"] + fa,
                cache=f"{stem}-{g}.compress.json")
        ours[g] = s
        save(f"{stem}-{g}.compress.json", s)
        if "error" in s:
            continue
        extra = ["--domain-baselines"] if s.get("domain_parameters", 0) > 0 else []
        e = run([a.nif, "eval", out, "--source", path, "--json", "--size", a.eval_size,
                 "--cameras", a.cameras, "--modes", "baseline,adaptive,lod,combined"] + fa + extra,
                cache=f"{stem}-{g}.eval.json")
        if "error" not in e:
            evals.append(save(f"{stem}-{g}.eval.json", e))
            for m in e.get("modes", []):
                cost_rows.append((stem, g, m))
            for d in e.get("domain_baselines", []):
                domain_rows.append((stem, g, d))
    # Charts: PSNR against ratio, every method; cost against image error, every mode.
    compress_files = [os.path.join(a.out, f"{stem}-{g}.compress.json") for g in ratios
                      if "error" not in ours[g]]
    run([a.nif, "chart", "psnr", base_file, *compress_files,
         "-o", os.path.join(a.charts, f"psnr-{stem}.png"),
         "-o", os.path.join(a.charts, f"psnr-{stem}.svg")], parse=False)
    if evals:
        run([a.nif, "chart", "cost", *evals, "-o", os.path.join(a.charts, f"cost-{stem}.png")],
            parse=False)
    by = {(r["method"], str(int(r["ratio_target"]) if float(r["ratio_target"]).is_integer()
                            else r["ratio_target"])): r for r in base} if isinstance(base, list) else {}
    for g in ratios:
        s = ours[g]
        cells = []
        cells.append("refused: " + s["error"] if "error" in s else
                     f"{s['psnr_db']:.2f} (γ {s['ratio']:.0f}, {s['byte_ratio']:.0f}×)")
        for m in ("SZ3", "ZFP", "SPERR", "TTHRESH"):
            r = by.get((m, g))
            if r is None:
                cells.append("—")
            elif r.get("error"):
                cells.append("n/a: " + r["error"].split(":")[0])
            else:
                cells.append(f"{r['psnr_db']:.2f} (γ {r['ratio']:.0f}, {r['byte_ratio']:.1f}×)")
        rd_rows.append((src + (f" ({field})" if field else ""), g, cells))

print("\n### Rate–distortion: PSNR dB (γ reached, bytes ratio with coordinates)\n")
print("| data | γ asked | nif | SZ3 | ZFP | SPERR | TTHRESH |")
print("|---|---|---|---|---|---|---|")
for name, g, cells in rd_rows:
    print(f"| {name} | {g} | " + " | ".join(cells) + " |")

print("\n### Speed against accuracy: every mode and ratio\n")
print("| data | γ | mode | queries / pixel | median frame s | image IoU | depth error | colour PSNR dB |")
print("|---|---|---|---|---|---|---|---|")
for stem, g, m in cost_rows:
    print(f"| {stem} | {g} | {m['mode']} | {f(m.get('queries_per_pixel'), '{:.2f}')} | "
          f"{f(m.get('frame_seconds'), '{:.4f}')} | {f(m.get('image_iou'), '{:.4f}')} | "
          f"{f(m.get('depth_error'), '{:.5f}')} | {f(m.get('color_psnr'), '{:.2f}')} |")

if domain_rows:
    print("\n### Domain: neural SDF against mesh baselines at equal bytes\n")
    print("| data | γ | domain | bytes | sign accuracy | IoU | Chamfer (r) | outside px | missing px |")
    print("|---|---|---|---|---|---|---|---|---|")
    for stem, g, d in domain_rows:
        print(f"| {stem} | {g} | {d.get('name', d.get('domain', '?'))} | {d.get('bytes')} | "
              f"{f(d.get('sign_accuracy'), '{:.4f}')} | {f(d.get('iou'), '{:.3f}')} | "
              f"{f(d.get('chamfer'), '{:.4f}')} | {d.get('outside_pixels', '—')} | "
              f"{d.get('missing_pixels', '—')} |")
