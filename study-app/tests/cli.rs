//! The `study-app` binary as a user runs it.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use std::process::Command;

fn study_app(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_study-app"))
        .args(args)
        .output()
        .expect("study-app runs")
}

#[test]
fn default_run_checks_the_reference_study_and_plans_24_participants() {
    let out = study_app(&[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("1 practice + 91 main per participant"),
        "{text}"
    );
    let participants: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("participant "))
        .collect();
    assert_eq!(participants.len(), 24, "{text}");
    assert_eq!(
        participants
            .iter()
            .filter(|l| l.contains(" image "))
            .count(),
        12,
        "{text}"
    );
    assert_eq!(
        participants
            .iter()
            .filter(|l| l.contains(" video "))
            .count(),
        12,
        "{text}"
    );
    assert!(text.contains("participant  24"));
}

#[test]
fn plan_json_is_reproducible() {
    let a = study_app(&["plan", "--participants", "2", "--seed", "9", "--json"]);
    let b = study_app(&["plan", "--participants", "2", "--seed", "9", "--json"]);
    assert!(a.status.success());
    assert_eq!(a.stdout, b.stdout);
    let schedules: serde_json::Value = serde_json::from_slice(&a.stdout).unwrap();
    assert_eq!(schedules.as_array().unwrap().len(), 2);
    assert_eq!(schedules[0]["trials"].as_array().unwrap().len(), 92);
    assert_eq!(schedules[0]["generator"], "chacha20");
}

#[test]
fn a_bad_protocol_fails_with_its_location() {
    let dir = std::env::temp_dir().join(format!("mien-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    let text =
        protocols::MIENCAP_PROTOCOL_TOML.replace("expected_trials = 91", "expected_trials = 90");
    std::fs::write(&path, text).unwrap();
    let out = study_app(&["check", "--protocol", path.to_str().unwrap()]);
    assert!(!out.status.success());
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr.contains("bad.toml:") && stderr.contains("expected_trials = 90"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
