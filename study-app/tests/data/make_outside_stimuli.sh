#!/usr/bin/env bash
# Makes stimuli as labs bring them from other tools, each a few kilobytes (ffmpeg with libx264 and
# libwebp; Debian: apt-get install ffmpeg):
#   face-64x48.jpg     — JPEG (a camera or Maya's playblast)
#   face-64x48.webp    — lossless WebP
#   gray16-256x4.png   — 16-bit RGB PNG (Blender's default), a ramp whose column x is x·257,
#                        so it must show as 8-bit x
#   clip-64x48.mov     — H.264 4:2:0 in a QuickTime MOV, 12 frames at 24 fps
#   clip-audio-64x48.mov — the same with an AAC audio track: QuickTime's sound description,
#                        which the mp4 crate does not read (refused with the fix)
#   clip-audio-64x48.mp4 — H.264 + AAC in MP4, as RAVDESS ships (played silently, with a note)
set -euo pipefail
cd "$(dirname "$0")"
ff() { ffmpeg -hide_banner -loglevel error -y "$@"; }
ff -f lavfi -i "testsrc2=size=64x48:rate=1" -frames:v 1 -q:v 3 face-64x48.jpg
ff -f lavfi -i "testsrc2=size=64x48:rate=1" -frames:v 1 -c:v libwebp -lossless 1 face-64x48.webp
ff -f lavfi -i "color=black:size=256x4,format=rgb48le,geq=r='X*257':g='X*257':b='X*257'" \
  -frames:v 1 -pix_fmt rgb48be gray16-256x4.png
ff -f lavfi -i "testsrc2=size=64x48:rate=24:duration=0.5" -c:v libx264 -pix_fmt yuv420p clip-64x48.mov
ff -f lavfi -i "testsrc2=size=64x48:rate=24:duration=0.5" -f lavfi -i "sine=frequency=440:duration=0.5" \
  -c:v libx264 -pix_fmt yuv420p -c:a aac -shortest clip-audio-64x48.mov
ff -f lavfi -i "testsrc2=size=64x48:rate=24:duration=0.5" -f lavfi -i "sine=frequency=440:duration=0.5" \
  -c:v libx264 -pix_fmt yuv420p -c:a aac -shortest clip-audio-64x48.mp4
# An image sequence as Blender renders one: sequence/f_0001.png … f_0006.png, 48 × 64 (portrait,
# so it is pillarboxed in the square stimulus area), one shade of blue per frame.
rm -rf sequence && mkdir -p sequence
for n in 1 2 3 4 5 6; do
  ff -f lavfi -i "color=c=0x0000$(printf '%02x' $((n * 40))):size=48x64" -frames:v 1 "sequence/f_000$n.png"
done
# The 4:4:4 clip (make_refused_clips.sh) converted by the command its refusal gives.
ff -i yuv444-32x32.mp4 -c:v libx264 -pix_fmt yuv420p yuv444-32x32-as-420.mp4
