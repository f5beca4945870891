"""Running `nif` from the bench scripts (compress_table.py, evaluation.py, quantise.py), which
import this module from their folder (`python3 bench/NAME.py` puts it on the path): the options
every one of them takes, and one run of a nif command that prints JSON."""
import argparse
import json
import subprocess
import sys


def arguments(nif, out, data="../shared/data"):
    """An argument parser with --nif, --data and --out, defaulting to the values given."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--nif", default=nif)
    ap.add_argument("--data", default=data)
    ap.add_argument("--out", default=out)
    return ap


def run_nif(cmd, parse=True, echo=True):
    """Runs the command line `cmd` (echoed to stderr first with `echo`): the JSON it prints ({}
    without `parse`), or {"error": the last line of its stderr} (or "failed") when it fails."""
    if echo:
        print("$ " + " ".join(cmd), file=sys.stderr, flush=True)
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        lines = r.stderr.strip().splitlines()
        return {"error": lines[-1] if lines else "failed"}
    return json.loads(r.stdout) if parse else {}
