#!/usr/bin/env bash
# Makes a folder of clips named as RAVDESS names its files (MM-VV-EE-II-SS-RR-AA.mp4 in one
# folder per actor; shared/notes/experiment-software.md §5), for the example protocol
# protocols/examples/ravdess-recognition.toml. Each clip is 64 × 48, 6 frames at 24 fps, H.264
# 4:2:0, one flat colour per emotion (ffmpeg with libx264; Debian: apt-get install ffmpeg).
#   used:   video-only (02) speech (01) clips of 7 emotions at normal intensity (01),
#           statement 01, repetitions 01 and 02, actors 01 and 02 — 28 clips
#   unused: calm (02, no level in the protocol), statement 02 and full-AV (01) versions of
#           happy, and strong intensity of angry — the pattern matches them, the set passes
#           them over
set -euo pipefail
cd "$(dirname "$0")"
rm -rf ravdess && mkdir -p ravdess
colours=(x 808080 a0a0ff ffd040 4060c0 e03030 a040c0 60a040 ff80c0)
clip() { # modality channel emotion intensity statement repetition actor
  local dir="ravdess/Actor_$7"
  mkdir -p "$dir"
  ffmpeg -hide_banner -loglevel error -y -f lavfi \
    -i "color=c=0x${colours[10#$3]}:size=64x48:rate=24:duration=0.25" \
    -c:v libx264 -pix_fmt yuv420p -bitexact "$dir/$1-$2-$3-$4-$5-$6-$7.mp4"
}
for actor in 01 02; do
  for emotion in 01 03 04 05 06 07 08; do
    for repetition in 01 02; do
      clip 02 01 "$emotion" 01 01 "$repetition" "$actor"
    done
  done
  clip 02 01 02 01 01 01 "$actor"   # calm
  clip 02 01 03 01 02 01 "$actor"   # happy, the other statement
  clip 01 01 03 01 01 01 "$actor"   # happy, full audio-video
  clip 02 01 05 02 01 01 "$actor"   # angry, strong
done
