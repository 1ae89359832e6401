#!/usr/bin/env bash
# Makes the web-avatar fixtures, as glTF-Transform (npm @gltf-transform/cli) writes web
# avatars, from juno's head exported by this project:
#   source.glb     juno, textured (PNG, KHR_texture_transform), targets renamed and removed,
#                  floats, morph targets as sparse accessors
#   juno_web.glb   source with a lossless WebP texture (EXT_texture_webp), then
#                  meshopt-compressed (EXT_meshopt_compression, quantized): the test
#                  character juno_web.toml
#   vroid_web.glb  textured juno laid out as a VRoid Studio export (make-vroid.mjs: ARKit
#                  targets beside Fcl_* ones, some empty; nine 2048² textures; 246 joints),
#                  WebP (lossy) and meshopt as VRoid files are shipped for the web: the test
#                  character vroid_web.toml
# (Not made: glTF-Transform 4.5.1's `sparse` after `quantize` writes normalized sparse
# values as zeros, so a quantized sparse fixture would test its bug; gltf_read's unit
# tests cover normalized sparse accessors.)
# Needs cargo, Node.js and npm (the npm registry). Run from anywhere:
#   bash stimuli-gen/tests/data/web-avatar/make.sh
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cargo run -q --bin stimuli-gen -- export-gltf --character juno --out "$work/juno.glb"
cp "$here/make.mjs" "$here/make-vroid.mjs" "$work/"
(cd "$work" && npm init -y > /dev/null && npm install --silent --no-audit --no-fund \
  @gltf-transform/cli@4.5.1 @gltf-transform/core@4.5.1 @gltf-transform/extensions@4.5.1 sharp@0.35)
(cd "$work" && node make.mjs juno.glb textured.glb)
gt="$work/node_modules/.bin/gltf-transform"
"$gt" sparse "$work/textured.glb" "$work/source.glb"
"$gt" webp --lossless true "$work/source.glb" "$work/w.glb"
"$gt" meshopt "$work/w.glb" "$work/juno_web.glb"
(cd "$work" && node make-vroid.mjs textured.glb vroid.glb)
"$gt" webp "$work/vroid.glb" "$work/vroid_w.glb"
"$gt" meshopt "$work/vroid_w.glb" "$work/vroid_web.glb"
cp "$work/source.glb" "$work/juno_web.glb" "$work/vroid_web.glb" "$here/"
for glb in juno_web vroid_web; do "$gt" inspect "$here/$glb.glb" --format md > /dev/null; done
ls -l "$here"/*.glb
