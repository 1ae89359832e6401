//! A report whose p-values go below 1e-300 (1,000 correct answers of 1,000 against a chance of
//! one half: p = 2⁻¹⁰⁰⁰ ≈ 9.3e-302): every number in every table and in `results.json` is at
//! most 24 characters and reads back as the f64 it was written from.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use std::path::{Path, PathBuf};
use std::process::Command;

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien-tiny-p-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// 25 participants × 2 emotions × 40 trials, every answer right; a slider with an effect.
fn write_trials(path: &Path) {
    let mut text = String::from("participant,emotion,response,confidence\n");
    for p in 1..=25 {
        for (e, base) in [("a", 80.0), ("b", 20.0)] {
            for t in 0..40 {
                let confidence = base + f64::from(p % 5) + f64::from(t % 7) * 0.5;
                text += &format!("P{p:02},{e},{e},{confidence}\n");
            }
        }
    }
    std::fs::write(path, text).unwrap();
}

fn csv_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            csv_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "csv") {
            out.push(path);
        }
    }
}

/// Every number of a JSON value, as written.
fn json_numbers(value: &serde_json::Value, out: &mut Vec<serde_json::Number>) {
    match value {
        serde_json::Value::Number(n) => out.push(n.clone()),
        serde_json::Value::Array(items) => items.iter().for_each(|v| json_numbers(v, out)),
        serde_json::Value::Object(map) => map.values().for_each(|v| json_numbers(v, out)),
        _ => {}
    }
}

#[test]
fn numbers_below_1e_300_are_written_short_and_exact() {
    let dir = temp("report");
    let data = dir.join("trials.csv");
    write_trials(&data);
    let out = dir.join("report");
    let result = Command::new(env!("CARGO_BIN_EXE_analysis"))
        .arg("report")
        .arg(&data)
        .args([
            "--subject",
            "participant",
            "--within",
            "emotion",
            "--choice",
            "response",
            "--target",
            "emotion",
            "--options",
            "a,b",
            "--slider",
            "confidence=0..100",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let mut numbers = Vec::new();
    json_numbers(&json, &mut numbers);
    let tiny: Vec<f64> = numbers
        .iter()
        .filter_map(serde_json::Number::as_f64)
        .filter(|x| *x > 0.0 && *x < 1e-300)
        .collect();
    assert!(!tiny.is_empty(), "no p-value below 1e-300 in the report");
    for n in &numbers {
        let text = n.to_string();
        assert!(text.len() <= 24, "results.json: {text}");
        if let Some(x) = n.as_f64() {
            assert_eq!(text.parse::<f64>().unwrap(), x, "results.json: {text}");
        }
    }

    let mut files = Vec::new();
    csv_files(&out, &mut files);
    assert!(files.len() > 5, "{files:?}");
    let mut cells = 0;
    let mut tiny_cells = 0;
    for file in &files {
        let mut reader = csv::Reader::from_path(file).unwrap();
        for record in reader.records() {
            for cell in record.unwrap().iter() {
                let Ok(x) = cell.parse::<f64>() else {
                    continue;
                };
                cells += 1;
                tiny_cells += usize::from(x > 0.0 && x < 1e-300);
                assert!(cell.len() <= 24, "{}: {cell}", file.display());
                // Written exactly: the shortest text of the f64 it reads back as.
                assert_eq!(analysis::numbers::exact(x), cell, "{}", file.display());
            }
        }
    }
    assert!(
        cells > 100 && tiny_cells > 0,
        "{cells} numbers, {tiny_cells} below 1e-300"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
