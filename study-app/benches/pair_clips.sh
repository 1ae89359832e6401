#!/usr/bin/env bash
# The paired-clip playback benchmark (BENCHMARKS.md, "Paired clips side by side"): renders
# pair-clips.toml's 21 clips with stimuli-gen (256 px, 2 s at 24 fps, quick models), opens the
# session window on a 1280 × 720 Xvfb display with --frame-log, drives it with xdotool
# through the consent, the instructions and TRIALS paired trials (each answered after its
# clips have played), and reports per trial both members' first-frame presentation times from
# the frame log and the row's pair_onset_difference_ms.
#
#   study-app/benches/pair_clips.sh [APP] [STIMULI_GEN] [TRIALS]   # default target/release/…, 6
#
# MIEN_BENCH_STIMULI=dir reuses stimuli rendered before; MIEN_BENCH_PROTOCOL=file runs another
# protocol of the same stimuli (a sequential variant); MIEN_BENCH_TRIAL_SCREENSHOT=file.png
# saves the first trial's screen. Needs xvfb, xdotool, imagemagick (for screenshots).
set -euo pipefail
app=${1:-target/release/study-app}
generator=${2:-target/release/stimuli-gen}
trials=${3:-6}
here=$(cd "$(dirname "$0")" && pwd)
work=$(mktemp -d /tmp/mien-pair-clips.XXXXXX)
mkdir -p "$work/results"
stimuli=${MIEN_BENCH_STIMULI:-$work/stimuli}
if [ ! -f "$stimuli/manifest.json" ]; then
  "$generator" render --protocol "$here/pair-clips.toml" --size 256 --duration 2 --quick-models \
    --out "$stimuli" 2>/dev/null
fi

display=:78
Xvfb $display -screen 0 1280x720x24 -nolisten tcp >/dev/null 2>&1 &
xvfb=$!
trap 'kill $xvfb 2>/dev/null || true' EXIT
sleep 1
export DISPLAY=$display
mkdir -p -m 700 /tmp/xdg-bench && export XDG_RUNTIME_DIR=/tmp/xdg-bench
"$app" --protocol "${MIEN_BENCH_PROTOCOL:-$here/pair-clips.toml}" run --windowed --results "$work/results" \
  --stimuli "$stimuli" --frame-log "$work/frames.csv" 2> "$work/app.log" &
running=$!
sleep 4
window=$(xdotool search --sync --name "Mien study" | head -1)
xdotool windowmove "$window" 0 0 windowsize "$window" 1280 720
sleep 1
xdotool windowfocus --sync "$window"
xdotool mousemove ${MIEN_ID_X:-270} ${MIEN_ID_Y:-50}; sleep 0.3; xdotool click 1; sleep 0.3
xdotool type --delay 50 B01; sleep 0.3
xdotool mousemove ${MIEN_START_X:-52} ${MIEN_START_Y:-165}; sleep 0.3; xdotool click 1
sleep 2
for screen in consent instructions; do xdotool key Return; sleep 1.5; done
for trial in $(seq 1 "$trials"); do
  if [ "$trial" = 1 ] && [ -n "${MIEN_BENCH_TRIAL_SCREENSHOT:-}" ]; then
    sleep 1.2; import -window root "$MIEN_BENCH_TRIAL_SCREENSHOT"; sleep 1.8
  else
    sleep 3
  fi
  # Left, right, no preference in turn, then Enter.
  case $((trial % 3)) in 1) key=Left ;; 2) key=Right ;; *) key=Down ;; esac
  xdotool key $key; sleep 0.3; xdotool key Return; sleep 0.8
done
sleep 1
kill $running 2>/dev/null || true
wait $running 2>/dev/null || true

echo "== the app's summary per clip"
grep '^clip ' "$work/app.log" || { echo "no clip summary; the app said:"; cat "$work/app.log"; }
echo "== both members' first frames (frame log) and the rows' onset difference"
python3 - "$work/frames.csv" "$work/results/pair-clips/sub-B01/sub-B01_ses-1_trials.csv" <<'PY'
import csv, sys
frames = list(csv.DictReader(open(sys.argv[1])))
rows = list(csv.DictReader(open(sys.argv[2])))
for row in rows:
    trial = str(int(row["trial_index"]) + 1)  # the frame log numbers trials from 1
    first = {r["stimulus_id"]: float(r["presented_ms"]) for r in frames
             if r["trial"] == trial and r["frame"] == "0"}
    counts = {}
    for r in frames:
        if r["trial"] == trial:
            counts[r["stimulus_id"]] = counts.get(r["stimulus_id"], 0) + 1
    a, b = row["a_stimulus_id"], row["b_stimulus_id"]
    print(f"trial {row['trial_number']}: a {a} frame 0 at {first.get(a, float('nan')):.1f} ms ({counts.get(a, 0)} frames), "
          f"b {b} frame 0 at {first.get(b, float('nan')):.1f} ms ({counts.get(b, 0)} frames); "
          f"row pair_onset_difference_ms = {row['pair_onset_difference_ms']}; answer {row['natural']} ({row['natural_level']})")
PY
echo "(work folder: $work)"
