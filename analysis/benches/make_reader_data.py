#!/usr/bin/env python3
"""Long-format CSVs for timing `analysis anova`'s reader: participant x 4 characters x 7 emotions
x 3 methods, one score per cell (the shape `benches/anova.rs` writes), for n = 24, 1,000 and
10,000 participants. Usage: make_reader_data.py OUT_DIR"""
import random
import sys
from pathlib import Path

CHARACTERS = ["mira", "juno", "rafe", "milo"]
EMOTIONS = ["neutral", "anger", "sadness", "fear", "disgust", "happiness", "surprise"]
METHODS = ["blendshape", "nrt", "rt"]

out = Path(sys.argv[1])
out.mkdir(parents=True, exist_ok=True)
for n in (24, 1000, 10000):
    rng = random.Random(n)
    effects = [rng.uniform(-0.5, 0.5) for _ in range(84)]
    lines = ["participant,character,emotion,method,score"]
    for p in range(n):
        intercept = rng.uniform(-1, 1)
        cell = 0
        for c in CHARACTERS:
            for e in EMOTIONS:
                for m in METHODS:
                    score = 4 + intercept + effects[cell] + rng.uniform(-1, 1) + rng.uniform(-1, 1)
                    lines.append(f"p{p:05},{c},{e},{m},{score:.3f}")
                    cell += 1
    (out / f"anova_n{n}.csv").write_text("\n".join(lines) + "\n")
