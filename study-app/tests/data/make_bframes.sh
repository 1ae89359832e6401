#!/usr/bin/env bash
# Makes bframes-64x64-24fps.mp4: 1 s of 64×64 at 24 fps, H.264 High profile with 3 B-frames
# between P-frames (decode order differs from presentation order, as in RAVDESS and most
# camera/ffmpeg exports), each frame 9 grey levels brighter than the last so a test can tell
# the order frames come out in. Needs ffmpeg with libx264 (Debian: apt-get install ffmpeg).
set -euo pipefail
cd "$(dirname "$0")"
ffmpeg -hide_banner -loglevel error -y \
  -f lavfi -i "nullsrc=s=64x64:r=24:d=1,format=gray,geq=lum='20+N*9'" \
  -c:v libx264 -preset medium -profile:v high -bf 3 -g 24 -pix_fmt yuv420p \
  -movflags +faststart bframes-64x64-24fps.mp4
