//! Benchmark: the reference design's 4 × 7 × 3 repeated-measures ANOVA at n = 24, 1,000 and
//! 10,000 participants, from CSV (read, filter, aggregate, ANOVA, post-hoc, assumption checks)
//! and from memory (the ANOVA alone).
//!
//! ```sh
//! cargo bench -p analysis --bench anova            # writes target/bench-data/anova_n*.csv
//! ```
//! The CSVs it writes are the input for the statsmodels comparison in the top-level `BENCHMARKS.md`.
//! A plain bench binary (no criterion): each figure is the median of repeated runs.

use std::path::{Path, PathBuf};
use std::time::Instant;

use analysis::{AnalysisOptions, Spec, analyze, load_csv, rm_anova};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;

const CHARACTERS: [&str; 4] = ["mira", "juno", "rafe", "milo"];
const EMOTIONS: [&str; 7] = [
    "neutral",
    "anger",
    "sadness",
    "fear",
    "disgust",
    "happiness",
    "surprise",
];
const METHODS: [&str; 3] = ["blendshape", "nrt", "rt"];

/// A seeded long-format CSV: participant, character, emotion, method, score (one row per cell).
fn write_csv(path: &Path, n: usize) -> std::io::Result<()> {
    let mut rng = ChaCha20Rng::seed_from_u64(n as u64);
    let mut out = String::from("participant,character,emotion,method,score\n");
    let cell_effects: Vec<f64> = (0..84).map(|_| rng.random_range(-0.5..0.5)).collect();
    for p in 0..n {
        let intercept: f64 = rng.random_range(-1.0..1.0);
        let mut cell = 0;
        for c in CHARACTERS {
            for e in EMOTIONS {
                for m in METHODS {
                    let noise: f64 = rng.random_range(-1.0..1.0) + rng.random_range(-1.0..1.0);
                    let score = 4.0 + intercept + cell_effects[cell] + noise;
                    out += &format!("p{p:05},{c},{e},{m},{score:.3}\n");
                    cell += 1;
                }
            }
        }
    }
    std::fs::write(path, out)
}

fn median_seconds(runs: usize, mut f: impl FnMut()) -> f64 {
    let mut times: Vec<f64> = (0..runs)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[runs / 2]
}

fn main() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/bench-data");
    std::fs::create_dir_all(&dir).expect("create target/bench-data");
    let spec = Spec {
        subject: "participant".into(),
        within: vec!["character".into(), "emotion".into(), "method".into()],
        dv: "score".into(),
        ..Spec::default()
    };
    println!(
        "{:>7} {:>9} {:>14} {:>14}",
        "n", "rows", "from CSV (s)", "in memory (s)"
    );
    for n in [24, 1_000, 10_000] {
        let path = dir.join(format!("anova_n{n}.csv"));
        if !path.exists() {
            write_csv(&path, n).expect("write benchmark CSV");
        }
        let runs = if n > 1_000 { 3 } else { 7 };
        let from_csv = median_seconds(runs, || {
            let loaded = load_csv(&path, &spec).expect("load");
            let report = analyze(&loaded, &spec, &AnalysisOptions::default()).expect("analyze");
            std::hint::black_box(report);
        });
        let loaded = load_csv(&path, &spec).expect("load");
        let in_memory = median_seconds(runs, || {
            std::hint::black_box(rm_anova(&loaded.data).expect("anova"));
        });
        println!("{n:>7} {:>9} {from_csv:>14.4} {in_memory:>14.4}", n * 84);
    }
}
