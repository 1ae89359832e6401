//! `analysis report` against independent references: scikit-learn's confusion matrix, and a
//! whole simulated study with planted effects.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use std::path::{Path, PathBuf};

use analysis::report::{ReportOptions, run, trials::Mapping};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn temp_out(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien-report-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn confusion_matrices_equal_scikit_learn() {
    let out = temp_out("sklearn");
    let options = ReportOptions {
        out: out.clone(),
        mapping: Mapping::default(),
        per_character: false,
        progress: false,
    };
    let report = run(
        &protocols::miencap().unwrap(),
        &[fixture("confusion_trials.csv")],
        &options,
    )
    .unwrap();
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("confusion.expected.json")).unwrap())
            .unwrap();
    let matrices = expected["matrices"].as_array().unwrap();
    assert_eq!(matrices.len(), 8);
    for x in matrices {
        let m = report
            .confusion
            .iter()
            .find(|m| m.media == x["media"] && m.source == x["source"] && m.character.is_none())
            .unwrap();
        assert_eq!(
            m.columns,
            expected["labels"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_str().unwrap())
                .collect::<Vec<_>>()
        );
        for (row, expected_row) in m.percent.iter().zip(x["percent"].as_array().unwrap()) {
            for (value, e) in row.iter().zip(expected_row.as_array().unwrap()) {
                assert!(
                    (value - e.as_f64().unwrap()).abs() < 1e-9,
                    "{} {}: {value} vs {e}",
                    m.media,
                    m.source
                );
            }
        }
    }
    std::fs::remove_dir_all(&out).unwrap();
}
