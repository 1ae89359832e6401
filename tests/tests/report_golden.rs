//! The reference report stays what it was before the report became general: every number of
//! every table equal to the golden tables of `tests/golden/miencap-report` (see its README).
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use analysis::report::{ReportOptions, run};

fn rows(path: &Path) -> Vec<BTreeMap<String, String>> {
    let mut reader = csv::Reader::from_path(path).unwrap();
    let header: Vec<String> = reader
        .headers()
        .unwrap()
        .iter()
        .map(str::to_owned)
        .collect();
    reader
        .records()
        .map(|r| {
            header
                .iter()
                .cloned()
                .zip(r.unwrap().iter().map(str::to_owned))
                .collect()
        })
        .collect()
}

#[test]
fn the_reference_report_equals_the_golden_tables() {
    let root = std::env::temp_dir().join(format!("mien-golden-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let protocol = protocols::miencap().unwrap();
    let results = root.join("results");
    study_app::simulate::simulate(
        &protocol,
        &results,
        24,
        protocol.randomization.seed,
        std::time::Duration::ZERO,
        None,
    )
    .unwrap();
    let out = root.join("report");
    let options = ReportOptions {
        confusion_per: Some("character".to_owned()),
        ..ReportOptions::new(out.clone())
    };
    run(&protocol, &[results], &options, &mut |_| {}).unwrap();
    let golden = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("golden/miencap-report");
    let mut compared = 0;
    for entry in std::fs::read_dir(&golden).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "csv") {
            continue;
        }
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let today = out
            .join("tables")
            .join(name.replace("recognition", "expression"));
        assert!(today.exists(), "{name}: no such table today");
        let (old, new) = (rows(&path), rows(&today));
        assert_eq!(old.len(), new.len(), "{name}: row count");
        for (line, (a, b)) in old.iter().zip(&new).enumerate() {
            for (column, value) in a {
                let today = b.get(column);
                // The same f64 written in its shortest form today (`2.7483381453944577e-05`
                // where the golden table has `0.000027483381453944577`) is the same value.
                let same_number = matches!(
                    (value.parse::<f64>(), today.map(|t| t.parse::<f64>())),
                    (Ok(x), Some(Ok(y))) if x.to_bits() == y.to_bits()
                );
                if !same_number {
                    assert_eq!(today, Some(value), "{name}:{}: column {column}", line + 2);
                }
            }
        }
        compared += 1;
    }
    assert_eq!(compared, 68, "every golden table compared");
    std::fs::remove_dir_all(&root).unwrap();
}
