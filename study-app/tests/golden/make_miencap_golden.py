#!/usr/bin/env python3
"""Golden files of the reference study's simulated sessions, made with the simulator as it was
before the results row followed the protocol (commit a32cde9), so the generalised code can be
held to the same bytes:

    git checkout a32cde9 && cargo build -p study-app
    target/debug/study-app simulate --participants 24 --out /tmp/golden-old
    python3 study-app/tests/golden/make_miencap_golden.py /tmp/golden-old

Writes, beside this script, the first two participants' trials CSVs (one image, one video)
and the SHA-256 of all 24, each with the `protocol_sha256` column removed (the protocol file
itself changed, so that column must differ).
"""
import csv
import hashlib
import io
import sys
from pathlib import Path

here = Path(__file__).parent
results = Path(sys.argv[1]) / "miencap"


def without_protocol_hash(path: Path) -> str:
    rows = list(csv.reader(path.open(newline="", encoding="utf-8")))
    drop = rows[0].index("protocol_sha256")
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    for row in rows:
        writer.writerow(row[:drop] + row[drop + 1 :])
    return out.getvalue()


lines = []
for p in range(1, 25):
    text = without_protocol_hash(results / f"sub-S{p:02}" / f"sub-S{p:02}_ses-1_trials.csv")
    lines.append(f"{hashlib.sha256(text.encode()).hexdigest()}  S{p:02}\n")
    if p <= 2:
        (here / f"miencap-simulated-S{p:02}.csv").write_text(text, encoding="utf-8")
(here / "miencap-simulated.sha256").write_text("".join(lines), encoding="utf-8")
