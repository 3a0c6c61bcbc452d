"""Flip single bits in a copy of a bag and see what ``road-id identify`` makes of each.

    python tools/bag_bitflip.py bags/sample_c80 --flips 40 --seed 1

Each trial copies the bag, flips one bit at a uniformly drawn byte of its MCAP file(s),
runs ``road-id identify`` on the copy and sorts the outcome:

* ``same``: exit 0, the profile equals the one of the intact bag;
* ``warned``: exit 0 with a warning naming the damaged chunk (or summary);
* ``error``: exit 2 with a one-line error;
* ``traceback``: a Python traceback on stderr;
* ``silent``: exit 0, no warning, and a different profile (the case that must not occur).
"""
from __future__ import annotations

import argparse
import os
import random
import shutil
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def identify(bag: Path, out: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "road_id.cli", "identify", str(bag), "--out",
                           str(out)], capture_output=True, text=True, env=env, timeout=300)


def classify(proc: subprocess.CompletedProcess[str], out: Path, reference: str) -> str:
    if "Traceback" in proc.stderr:
        return "traceback"
    if proc.returncode != 0:
        return "error"
    if "damaged chunk" in proc.stderr or "read without the index" in proc.stderr \
            or "without the index" in proc.stderr:
        return "warned"
    return "same" if out.read_text() == reference else "silent"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path)
    parser.add_argument("--flips", type=int, default=24)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        ref = identify(args.bag, tmp / "ref.csv")
        if ref.returncode != 0:
            print(ref.stderr, file=sys.stderr)
            return 1
        reference = (tmp / "ref.csv").read_text()
        files = sorted(args.bag.glob("*.mcap"))
        sizes = [f.stat().st_size for f in files]
        outcomes: Counter[str] = Counter()
        for trial in range(args.flips):
            pos = rng.randrange(sum(sizes))
            k = 0
            while pos >= sizes[k]:
                pos -= sizes[k]
                k += 1
            bit = rng.randrange(8)
            copy = tmp / f"flip{trial}"
            shutil.copytree(args.bag, copy)
            target = copy / files[k].name
            data = bytearray(target.read_bytes())
            data[pos] ^= 1 << bit
            target.write_bytes(bytes(data))
            out = tmp / f"flip{trial}.csv"
            proc = identify(copy, out)
            outcome = classify(proc, out, reference)
            outcomes[outcome] += 1
            last = (proc.stderr.strip().splitlines() or [""])[-1]
            print(f"{trial:3d} {files[k].name} byte {pos:>8} bit {bit}: {outcome:9s} {last[:150]}")
            shutil.rmtree(copy)
        print(f"{args.flips} flips: " + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
