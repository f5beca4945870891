#!/usr/bin/env python3
"""Issue 14 item 4: which SDF sampling, loss and shape make the neural boundary hold.

Runs the `sdf_study` example of nif-train (one domain network per run, at `nif compress`'s
budget for the ratio) over a grid of choices, each with several seeds, and prints a Markdown
table of the means: sign accuracy within 0.01 r of the boundary, at uniform points of the
bounding ball, and the volume IoU there.

    cargo build --release -p nif-train --example sdf_study
    python3 bench/sdf_study.py [--bin target/release/examples/sdf_study] [--data DIR]
        [--ratio 50] [--seeds 0,1,2] [--only NAME,...] [--json OUT.jsonl]
"""
import argparse
import json
import statistics
import subprocess
import sys

# name → flags of the example. OLD is the default before this study (20,000 steps at lr 0.003,
# plain squared error); every other row changes OLD by what its name says. The last row is the
# default it chose (the preset's 60,000 steps at lr 0.01, `nif compress`'s clamp 0.05).
OLD = ["--steps", "20000", "--lr", "0.003"]
VARIANTS = [
    ("old default", OLD),
    ("sigma-near 0.005", OLD + ["--sigma-near", "0.005"]),
    ("sigma-near 0.0025", OLD + ["--sigma-near", "0.0025"]),
    ("sigma-far 0.05", OLD + ["--sigma-far", "0.05"]),
    ("uniform 0.1", OLD + ["--uniform", "0.1"]),
    ("uniform 0.4", OLD + ["--uniform", "0.4"]),
    ("clamp 0.1", OLD + ["--clamp", "0.1"]),
    ("clamp 0.05", OLD + ["--clamp", "0.05"]),
    ("clamp 0.02", OLD + ["--clamp", "0.02"]),
    ("3 layers", OLD + ["--layers", "3"]),
    ("4 layers", OLD + ["--layers", "4"]),
    ("batch 1024", OLD + ["--batch", "1024"]),
    ("lr 0.001", ["--steps", "20000", "--lr", "0.001"]),
    ("lr 0.01", ["--steps", "20000", "--lr", "0.01"]),
    ("steps 60000", ["--steps", "60000", "--lr", "0.003"]),
    ("steps 200000", ["--steps", "200000", "--lr", "0.003"]),
    ("steps 60000 + clamp 0.05", ["--steps", "60000", "--lr", "0.003", "--clamp", "0.05"]),
    ("steps 60000 + lr 0.01", ["--steps", "60000", "--lr", "0.01"]),
    ("new default: steps 60000 + lr 0.01 + clamp 0.05", ["--clamp", "0.05"]),
]
DATA = ["bunny.obj", "cow.obj", "disk_out_ref.vtu"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", default="target/release/examples/sdf_study")
    ap.add_argument("--data", default="../shared/data")
    ap.add_argument("--ratio", default="50")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--only", default="", help="variant names, separated by semicolons")
    ap.add_argument("--extra", default="", help="flags added to every run")
    ap.add_argument("--json", help="append every run's JSON line here")
    a = ap.parse_args()
    only = [s.strip() for s in a.only.split(";") if s.strip()]
    variants = [v for v in VARIANTS if not only or v[0] in only]
    seeds = a.seeds.split(",")
    rows = {}
    out = open(a.json, "a") if a.json else None
    for name, flags in variants:
        for d in DATA:
            runs = []
            for s in seeds:
                cmd = [a.bin, "--data", f"{a.data}/{d}", "--ratio", a.ratio, "--seed", s]
                cmd += flags + a.extra.split()
                line = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
                r = json.loads(line.strip().splitlines()[-1])
                r["variant"] = name
                runs.append(r)
                if out:
                    out.write(json.dumps(r) + "\n")
                    out.flush()
            rows[(name, d)] = runs
            m = lambda k: statistics.mean(r[k] for r in runs)
            print(f"{name:18} {d:18} near {m('near_sign_accuracy'):.4f} "
                  f"uniform {m('uniform_sign_accuracy'):.4f} iou {m('volume_iou'):.4f} "
                  f"s {m('seconds'):.1f}", file=sys.stderr, flush=True)
    head = "| choice | " + " | ".join(
        f"{d.split('.')[0]} near / IoU" for d in DATA) + " | mean near |"
    print(head)
    print("|---" * (len(DATA) + 2) + "|")
    for name, _ in variants:
        cells, nears = [], []
        for d in DATA:
            runs = rows[(name, d)]
            near = [r["near_sign_accuracy"] for r in runs]
            iou = statistics.mean(r["volume_iou"] for r in runs)
            sd = statistics.stdev(near) if len(near) > 1 else 0.0
            cells.append(f"{statistics.mean(near):.3f} ± {sd:.3f} / {iou:.3f}")
            nears.append(statistics.mean(near))
        print(f"| {name} | " + " | ".join(cells) + f" | {statistics.mean(nears):.3f} |")


if __name__ == "__main__":
    main()
