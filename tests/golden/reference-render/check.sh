#!/usr/bin/env bash
# Renders the reference study as these hashes were taken — on the build before stimuli-gen read
# `[roles]` (commit 55aae25), on the 2-core CI-like VM (lavapipe) — and compares every file:
#   bash tests/golden/reference-render/check.sh            # render --size 64 --duration 0.5
#   bash tests/golden/reference-render/check.sh --quick    # the same with --quick-models
# The manifest is compared without its protocol hash (the protocol file gained [roles]).
# Pixels and the learned models depend on the CPU (llvmpipe's and candle's SIMD paths), so on
# another machine images, clips and nrt/rt tracks may differ; tests/tests/pipeline_e2e.rs checks
# the CPU-exact part (performances, human and blendshape tracks) on every run.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../../.." && pwd)
if [[ "${1:-}" == "--quick" ]]; then
  name=quick-64px-12f; extra=(--quick-models)
else
  name=reference-64px-0.5s; extra=()
fi
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
(cd "$root" && cargo run -q --bin stimuli-gen -- render --size 64 --duration 0.5 "${extra[@]}" --out "$out" >/dev/null)
(cd "$out" && find . -type f ! -name manifest.json | sort | sed 's|^\./||' | xargs sha256sum) \
  | diff "$here/$name.sha256" - && echo "files: all $(wc -l < "$here/$name.sha256") match"
python3 - "$out/manifest.json" "$here/$name.manifest.sha256" <<'PY'
import hashlib, json, sys
manifest = json.load(open(sys.argv[1]))
manifest.pop("protocol_sha256")
digest = hashlib.sha256(json.dumps(manifest, sort_keys=True).encode()).hexdigest()
expected = open(sys.argv[2]).read().split()[0]
print("manifest (without protocol_sha256):", "matches" if digest == expected else f"DIFFERS: {digest}")
sys.exit(digest != expected)
PY
