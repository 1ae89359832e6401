#!/usr/bin/env python3
"""Writes one trial CSV of N participants for the report's memory benchmark (BENCHMARKS.md,
"The study report"): the trial rows of a simulated results folder (`study-app simulate`),
participant k's rows copied under a new id for participant k mod 24, so the file has every
column and check of a real study at N times the size. Standard library only.

    python3 analysis/benches/make_large_results.py /tmp/bench-results/miencap 10000 /tmp/large_10000.csv
"""
import csv
import pathlib
import sys

source, n, out = pathlib.Path(sys.argv[1]), int(sys.argv[2]), pathlib.Path(sys.argv[3])
files = sorted(source.glob("sub-*/*_trials.csv"))
if not files:
    sys.exit(f"{source}: no *_trials.csv (run `study-app simulate --out ...` first)")
participants = []
for f in files:
    with f.open(newline="") as handle:
        reader = csv.DictReader(handle)
        header = reader.fieldnames
        participants.append(list(reader))
with out.open("w", newline="") as handle:
    writer = csv.DictWriter(handle, fieldnames=header, lineterminator="\n")
    writer.writeheader()
    for k in range(n):
        for row in participants[k % len(participants)]:
            writer.writerow({**row, "participant_id": f"L{k:05d}"})
print(f"wrote {out}: {n} participants, {out.stat().st_size / 1e6:.0f} MB")
