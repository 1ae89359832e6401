//! A session killed with SIGKILL at many random moments, resumed each time, loses nothing:
//! it ends with every trial exactly once, in the original order.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use std::process::{Command, Stdio};
use std::time::Duration;

use protocols::rng::{Purpose, Stream};

#[test]
fn fifty_sigkills_lose_no_trial_and_repeat_none() {
    let results = std::env::temp_dir().join(format!("mien-crash-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&results);
    let protocol = protocols::miencap().unwrap();
    let schedule = protocols::schedule(&protocol, protocol.randomization.seed, 0).unwrap();
    let csv = results.join("miencap/sub-S01/sub-S01_ses-1_trials.csv");
    let mut rng = Stream::new("crash-test", 50, Purpose::Order(0));
    let mut kills = 0;
    let mut runs = 0;
    let mut completed = false;
    while !completed {
        runs += 1;
        assert!(runs < 400, "the session never completed");
        let mut child = Command::new(env!("CARGO_BIN_EXE_study-app"))
            .args([
                "simulate",
                "--participants",
                "1",
                "--trial-pause-ms",
                "15",
                "--out",
            ])
            .arg(&results)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        if kills < 50 {
            // A random moment: from the process start to well into the session.
            std::thread::sleep(Duration::from_micros(rng.below(45_000) as u64));
            if child.try_wait().unwrap().is_none() {
                child.kill().unwrap(); // SIGKILL on Unix
                kills += 1;
            }
        }
        let output = child.wait_with_output().unwrap();
        if output.status.success() {
            completed = true;
        } else if output.status.code().is_some() {
            let stderr = String::from_utf8_lossy(&output.stderr);
            panic!("simulate failed on run {runs}: {stderr}");
        }
    }
    assert_eq!(kills, 50, "every kill landed before the session finished");
    let layout = protocols::RecordLayout::new(&protocol);
    let rows: Vec<protocols::TrialRecord> = csv::Reader::from_path(&csv)
        .unwrap()
        .records()
        .map(|r| layout.parse(&r.unwrap()).unwrap())
        .collect();
    let order: Vec<&str> = rows.iter().map(|r| r.stimulus_id.as_str()).collect();
    let expected: Vec<&str> = schedule
        .trials
        .iter()
        .map(|t| t.stimulus_id.as_str())
        .collect();
    assert_eq!(order, expected, "every trial once, in the original order");
    assert_eq!(rows.iter().filter(|r| !r.is_practice).count(), 91);
    let set_aside: Vec<String> = std::fs::read_dir(csv.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".torn") || n.contains(".interrupted"))
        .collect();
    eprintln!("{runs} runs, {kills} SIGKILLs; set aside: {set_aside:?}");
    let _ = std::fs::remove_dir_all(&results);
}
