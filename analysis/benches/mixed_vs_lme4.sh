#!/usr/bin/env bash
# `analysis mixed` (whole process: start, read the CSV, fit, vcov, print JSON) against lme4's
# glmer (fit only, in a running R) on the same data: the reference study's simulated trials
# (analysis/tests/fixtures/mixed/reference_glmm.csv, 24 participants × 84 character trials),
#   correct ~ method * character + target_emotion + (1 | participant_id) + (1 | stimulus_id)
# Needs: a release build (cargo build --release -p analysis), hyperfine, Rscript with r-cran-lme4.
#   bash analysis/benches/mixed_vs_lme4.sh [RUNS]
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
data="$root/analysis/tests/fixtures/mixed/reference_glmm.csv"
formula="correct ~ method * character + target_emotion + (1 | participant_id) + (1 | stimulus_id)"
runs=${1:-5}
echo "== lme4 glmer, fit only (median of $runs)"
Rscript "$root/analysis/benches/lme4_glmer.R" "$data" "$formula" "$runs" 2>&1 | grep -v boundary
echo "== analysis mixed, whole process (--no-lrt: the same fit and vcov as glmer)"
hyperfine --warmup 2 --runs 20 -N \
  "$root/target/release/analysis mixed $data --formula '$formula' --family binomial --no-lrt --json"
