//! Many participants at once over loopback: each an HTTP client that follows the page's
//! protocol through a whole session of the reference protocol (every screen, every trial sent
//! whole), all started together. Measured: each trial's time to acknowledgement (its 99th
//! percentile) and rows per second; checked: every session complete, 0 rows lost, 0 stored
//! twice. 40 participants here (CI); the full run is
//! `MIEN_LOAD_PARTICIPANTS=200 cargo test -p study-app --test online_load -- --nocapture`
//! (figures in BENCHMARKS.md).
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

mod common;

use std::time::{Duration, Instant};

use serde_json::{Value, json};

/// One participant's whole session; the acknowledgement time of each trial.
fn participant(base: &str, study: &Value, id: usize) -> Vec<Duration> {
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .timeout_global(Some(Duration::from_secs(120)))
        .build()
        .into();
    let post = |path: &str, body: &Value| -> Value {
        agent
            .post(format!("{base}{path}"))
            .send_json(body)
            .unwrap()
            .body_mut()
            .read_json()
            .unwrap()
    };
    let mut view = post(
        "/api/sessions",
        &json!({ "link": { "PROLIFIC_PID": format!("load{id}") } }),
    );
    let events = format!("/api/sessions/{}/events", view["token"].as_str().unwrap());
    let questions = study["questions"].as_array().unwrap();
    let mut acks = Vec::new();
    while view["screen"] != "end" {
        if view["screen"] == "trial" {
            let inputs: Vec<Value> = questions
                .iter()
                .enumerate()
                .map(|(i, q)| {
                    let value = match q["kind"].as_str().unwrap() {
                        "choice" => json!({ "option": q["options"][0]["name"] }),
                        "scale" => json!({ "point": q["min"] }),
                        _ => json!({ "position": q["min"] }),
                    };
                    json!({ "kind": "answer", "question": i, "value": value, "at_ms": 400.0 + i as f64 })
                })
                .collect();
            let event = json!({ "event": "trial", "index": view["index"], "inputs": inputs, "end": { "kind": "continue", "at_ms": 900.0 } });
            let sent = Instant::now();
            view = post(&events, &event);
            acks.push(sent.elapsed());
        } else {
            view = post(&events, &json!({ "event": "continue" }));
        }
    }
    assert_eq!(view["stored"], view["trials"], "participant {id}");
    acks
}

#[test]
fn many_participants_at_once_lose_nothing_and_store_nothing_twice() {
    let participants: usize = std::env::var("MIEN_LOAD_PARTICIPANTS")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(40);
    let protocol = protocols::miencap().unwrap();
    let (dir, base) = common::study("load", &protocol, "https://x.test/?cc={code}");
    let study: Value = ureq::get(format!("{base}/api/study"))
        .call()
        .unwrap()
        .body_mut()
        .read_json()
        .unwrap();
    let started = Instant::now();
    let threads: Vec<_> = (0..participants)
        .map(|id| {
            let (base, study) = (base.clone(), study.clone());
            std::thread::spawn(move || participant(&base, &study, id))
        })
        .collect();
    let mut acks: Vec<Duration> = threads
        .into_iter()
        .flat_map(|t| t.join().unwrap())
        .collect();
    let elapsed = started.elapsed();
    acks.sort();
    let p = |q: f64| acks[((acks.len() as f64 * q) as usize).min(acks.len() - 1)];
    let db = study_app::online::db::Database::open(&dir.join("study.sqlite"), &protocol).unwrap();
    let mut rows = 0;
    for token in db.tokens().unwrap() {
        let stored = db.trials(&token).unwrap();
        let schedule = db.session(&token).unwrap().unwrap().schedule;
        let indices: Vec<usize> = stored.iter().map(|r| r.trial_index).collect();
        assert_eq!(
            indices,
            (0..schedule.trials.len()).collect::<Vec<_>>(),
            "each row once"
        );
        rows += stored.len();
    }
    assert_eq!(db.tokens().unwrap().len(), participants);
    assert_eq!(rows, participants * 92, "0 rows lost");
    eprintln!(
        "{participants} participants at once: {rows} rows in {:.1} s ({:.0} rows/s); acknowledgement median {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        elapsed.as_secs_f64(),
        rows as f64 / elapsed.as_secs_f64(),
        p(0.5).as_secs_f64() * 1000.0,
        p(0.99).as_secs_f64() * 1000.0,
        acks.last().unwrap().as_secs_f64() * 1000.0
    );
    let _ = std::fs::remove_dir_all(&dir);
}
