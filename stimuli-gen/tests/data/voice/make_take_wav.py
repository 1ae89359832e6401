"""Makes take.wav, the voice of the test take (stimuli-gen/tests/voice.rs): 2 s of
"syllables" at 24 kHz, mono, 16-bit PCM — bursts of a 180 Hz voiced tone with harmonics,
80-250 ms long with 40-120 ms pauses, each with its own loudness, so a clip's sound can be
lined up against it by correlation. Python's standard library only, seeded:
    python3 stimuli-gen/tests/data/voice/make_take_wav.py
"""
import math
import pathlib
import random
import struct
import wave

RATE = 24_000
SECONDS = 2.0

rng = random.Random(20261221)
n = int(RATE * SECONDS)
envelope = [0.0] * n
t = int(0.05 * RATE)
while t < n:
    length = int(rng.uniform(0.08, 0.25) * RATE)
    loud = rng.uniform(0.3, 1.0)
    for i in range(length):
        if t + i < n:
            # A raised-cosine syllable.
            envelope[t + i] = loud * 0.5 * (1 - math.cos(2 * math.pi * i / length))
    t += length + int(rng.uniform(0.04, 0.12) * RATE)

samples = []
for i in range(n):
    x = i / RATE
    pitch = 180 * (1 + 0.05 * math.sin(2 * math.pi * 3 * x))
    phase = 2 * math.pi * pitch * x
    voiced = math.sin(phase) + 0.5 * math.sin(2 * phase) + 0.25 * math.sin(3 * phase)
    samples.append(int(12_000 * envelope[i] * voiced / 1.75))

out = pathlib.Path(__file__).with_name("take.wav")
with wave.open(str(out), "wb") as w:
    w.setnchannels(1)
    w.setsampwidth(2)
    w.setframerate(RATE)
    w.writeframes(b"".join(struct.pack("<h", s) for s in samples))
print(f"wrote {out} ({n} samples)")
