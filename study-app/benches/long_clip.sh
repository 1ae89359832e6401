#!/usr/bin/env bash
# The long-clip playback benchmark (BENCHMARKS.md, "The session window"): makes two
# 1280 × 720, 30 fps H.264 clips of SECONDS each with ffmpeg, writes their manifest, opens the
# session window full screen on a 1280 × 720 Xvfb display, drives it with xdotool
# through the consent, the instructions and both trials, and reports the app's peak memory
# (GNU time), its one-line timing summary per clip, and whether the frame log has every
# frame, in order.
#
#   study-app/benches/long_clip.sh [APP] [SECONDS]     # APP default target/release/study-app
#
# Needs ffmpeg (with libx264), xvfb, xdotool, GNU time. Run from the repository root.
set -euo pipefail
app=${1:-target/release/study-app}
seconds=${2:-60}
fps=30
here=$(cd "$(dirname "$0")" && pwd)
work=$(mktemp -d /tmp/mien-long-clip.XXXXXX)
mkdir -p "$work/stimuli/clips" "$work/results"
cp "$here/long-clip.toml" "$work/protocol.toml"

entries=()
for take in a b; do
  clip="$work/stimuli/clips/long_$take.mp4"
  ffmpeg -hide_banner -loglevel error -y \
    -f lavfi -i "testsrc2=size=${MIEN_BENCH_SIZE:-1280x720}:rate=$fps:duration=$seconds" \
    -c:v libx264 -preset veryfast -profile:v high -pix_fmt yuv420p -g $((2 * fps)) "$clip"
  sha=$(sha256sum "$clip" | cut -d' ' -f1)
  frames=$((seconds * fps))
  entries+=("{\"stimulus_id\": \"long_$take\", \"labels\": {\"take\": \"$take\"}, \"file\": \"clips/long_$take.mp4\", \"sha256\": \"$sha\", \"frames\": $frames, \"fps\": $fps, \"duration_s\": $seconds, \"apex_frame\": null}")
done
protocol_sha=$(sha256sum "$work/protocol.toml" | cut -d' ' -f1)
{
  printf '{"format_version": 1, "study_id": "long-clip", "protocol_sha256": "%s", "stimuli": [' "$protocol_sha"
  (IFS=,; printf '%s' "${entries[*]}")
  printf ']}\n'
} > "$work/stimuli/manifest.json"

display=:77
Xvfb $display -screen 0 1280x720x24 -nolisten tcp >/dev/null 2>&1 &
xvfb=$!
trap 'kill $xvfb 2>/dev/null || true' EXIT
sleep 1
export DISPLAY=$display
mkdir -p -m 700 /tmp/xdg-bench && export XDG_RUNTIME_DIR=/tmp/xdg-bench
# (A build from before the frame log has no --frame-log: its own summary line still counts.)
log_args=()
if "$app" run --help | grep -q -- --frame-log; then log_args=(--frame-log "$work/frames.csv"); fi
/usr/bin/time -v -o "$work/time.txt" "$app" --protocol "$work/protocol.toml" run --windowed \
  --results "$work/results" --stimuli "$work/stimuli" "${log_args[@]}" \
  2> "$work/app.log" &
timed=$!
sleep 4
# Xvfb has no window manager to make the window full screen: it is sized to the display.
# Then the setup form: type the participant id, press Start session. The positions are
# this layout's; MIEN_BENCH_SCREENSHOT=file.png saves what the script saw, to find them again
# if the form changes.
window=$(xdotool search --sync --name "Mien study" | head -1)
xdotool windowmove "$window" 0 0 windowsize "$window" ${MIEN_BENCH_WINDOW:-1280 720}
sleep 1
if [ -n "${MIEN_BENCH_SCREENSHOT:-}" ]; then import -window root "$MIEN_BENCH_SCREENSHOT"; fi
xdotool windowfocus --sync "$window"
xdotool mousemove ${MIEN_ID_X:-270} ${MIEN_ID_Y:-50}; sleep 0.3; xdotool click 1; sleep 0.3
xdotool type --delay 50 B01; sleep 0.3
xdotool mousemove ${MIEN_START_X:-52} ${MIEN_START_Y:-147}; sleep 0.3; xdotool click 1
sleep 2
for screen in consent instructions; do xdotool key Return; sleep 1.5; done
for take in a b; do
  if [ $take = a ] && [ -n "${MIEN_BENCH_TRIAL_SCREENSHOT:-}" ]; then
    sleep 3; import -window root "$MIEN_BENCH_TRIAL_SCREENSHOT"; sleep $((seconds - 1))
  else
    sleep $((seconds + 2))
  fi
  xdotool key 4; sleep 0.3; xdotool key Return; sleep 1
done
sleep 1
kill "$(pgrep -P $timed)" 2>/dev/null || kill $timed 2>/dev/null || true
wait $timed 2>/dev/null || true

echo "== timing (the app's summary per clip)"
grep '^clip ' "$work/app.log" || { echo "no clip summary; the app said:"; cat "$work/app.log"; }
echo "== peak memory"
grep -E 'Maximum resident set size' "$work/time.txt"
echo "== frame log"
[ -f "$work/frames.csv" ] && python3 - "$work/frames.csv" "$((seconds * fps))" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
expected = int(sys.argv[2])
for trial in sorted({r["trial"] for r in rows}):
    frames = [int(r["frame"]) for r in rows if r["trial"] == trial]
    late = [float(r["presented_ms"]) - float(r["due_ms"]) for r in rows if r["trial"] == trial]
    in_order = frames == sorted(frames)
    print(f"trial {trial}: {len(frames)}/{expected} frames presented, in order: {in_order}, "
          f"all present: {frames == list(range(expected))}, late by {sum(late)/len(late):.1f} ms mean, {max(late):.1f} ms max")
PY
echo "(work folder: $work)"
