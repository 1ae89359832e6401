#!/usr/bin/env bash
# Makes the clips the study app must refuse at a session's start, each a few kilobytes:
#   wide-4112x16.mp4  — wider than the 4,096-pixel limit (refused from the container header)
#   yuv444-32x32.mp4  — H.264 High 4:4:4 (openh264 decodes 4:2:0 only; refused from the SPS
#                       with the ffmpeg command that converts it)
#   yuv420p10-32x32.mp4 — 10-bit 4:2:0 (High 10; refused the same way)
# Needs ffmpeg with libx264 (Debian: apt-get install ffmpeg).
set -euo pipefail
cd "$(dirname "$0")"
make() {
  ffmpeg -hide_banner -loglevel error -y -f lavfi -i "testsrc2=size=$1:rate=24:duration=0.25" \
    -c:v libx264 -preset medium -pix_fmt "$2" -movflags +faststart "$3"
}
make 4112x16 yuv420p wide-4112x16.mp4
make 32x32 yuv444p yuv444-32x32.mp4
make 32x32 yuv420p10le yuv420p10-32x32.mp4
