#!/usr/bin/env python3
"""Time statsmodels AnovaRM on a 4 x 7 x 3 within design (reference timing for the Rust crate).

Usage (from the repository root, with the fixtures venv; see analysis/tests/fixtures/README.md):

    # make a seeded long-format CSV: participant, character, emotion, method, score
    /work/venv-fixtures/bin/python analysis/benches/anovarm_bench.py --generate 24 --out /tmp/n24.csv
    # time AnovaRM().fit() on it
    /work/venv-fixtures/bin/python analysis/benches/anovarm_bench.py /tmp/n24.csv

Timing prints one JSON line: {"n", "rows", "seconds", "runs", "process_seconds", versions}.
``seconds`` is the median of ``--repeat`` (default 3) AnovaRM(...).fit() calls on the data as read;
``process_seconds`` is the whole process from interpreter start-up (imports, CSV read, all runs).
Python is not needed by the Rust build or tests; this is only a reference point.
"""

from __future__ import annotations

import time

_T0 = time.perf_counter()

import argparse  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

FACTORS = ["character", "emotion", "method"]
LEVELS = [
    ["mira", "juno", "rafe", "milo"],
    ["neutral", "anger", "sadness", "fear", "disgust", "happiness", "surprise"],
    ["blendshape", "nrt", "rt"],
]


def process_seconds() -> float:
    """Seconds since the interpreter started (falls back to this module's import)."""
    try:
        with open(f"/proc/{os.getpid()}/stat") as fh:
            start_ticks = int(fh.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime") as fh:
            uptime = float(fh.read().split()[0])
        return uptime - start_ticks / os.sysconf("SC_CLK_TCK")
    except Exception:
        return time.perf_counter() - _T0


def generate(n: int, seed: int) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    shape = tuple(len(l) for l in LEVELS)
    cells = int(np.prod(shape))
    mu = 4.2 + rng.normal(0, 0.3, size=shape)
    X = mu.reshape(1, cells) + rng.normal(0, 0.7, size=(n, 1))
    X = X + rng.normal(0, 1, size=(n, 1)) * rng.normal(0, 0.3, size=cells)
    X = X + rng.normal(0, 1, size=(n, cells)) * 0.6 * np.exp(rng.normal(0, 0.45, size=cells))
    rows = []
    combos = [(a, b, c) for a in LEVELS[0] for b in LEVELS[1] for c in LEVELS[2]]
    for i in range(n):
        for j, (a, b, c) in enumerate(combos):
            rows.append((f"p{i + 1:02d}", a, b, c, f"{X[i, j]:.3f}"))
    return pd.DataFrame(rows, columns=["participant", *FACTORS, "score"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("csv", nargs="?", help="long-format CSV to time AnovaRM on")
    ap.add_argument("--generate", type=int, metavar="N", help="write a seeded CSV with N participants")
    ap.add_argument("--out", help="output path for --generate")
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)

    if args.generate is not None:
        if not args.out:
            ap.error("--generate needs --out")
        generate(args.generate, args.seed).to_csv(args.out, index=False, lineterminator="\n")
        print(json.dumps({"generated": args.out, "n": args.generate,
                          "rows": args.generate * 84, "seed": args.seed}))
        return 0
    if not args.csv:
        ap.error("give a CSV path, or --generate N --out FILE")

    import statsmodels
    from statsmodels.stats.anova import AnovaRM

    df = pd.read_csv(args.csv, dtype={"participant": str, **{f: str for f in FACTORS}})
    times = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        AnovaRM(df, "score", "participant", within=FACTORS).fit()
        times.append(time.perf_counter() - t)
    print(json.dumps({
        "n": int(df["participant"].nunique()),
        "rows": int(len(df)),
        "seconds": statistics.median(times),
        "runs": times,
        "process_seconds": process_seconds(),
        "statsmodels": statsmodels.__version__,
        "numpy": np.__version__,
        "cpus": os.cpu_count(),
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
