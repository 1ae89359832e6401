//! Online data through the lab's analysis: four participants take the reference protocol
//! through the study server's HTTP API (as the participant page does: each trial whole, its
//! answers timed from the onset), `study-app export` writes the database as the lab's results,
//! and `analysis report` reports them like lab sessions — every participant, every row, both
//! conditions.
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

// The study server's test helpers (stand-in stimuli, a server on a free port), shared with
// study-app's own online tests.
#[path = "../../study-app/tests/common/mod.rs"]
mod common;

use serde_json::{Value, json};

/// One participant's session through the API: every screen's button, each trial's questions
/// answered (varying with the participant and the trial) and Continue.
fn take_part(agent: &ureq::Agent, base: &str, study: &Value, participant: usize) {
    let post = |path: &str, body: Value| -> Value {
        let mut response = agent
            .post(format!("{base}{path}"))
            .send_json(&body)
            .unwrap();
        assert_eq!(response.status().as_u16(), 200);
        response.body_mut().read_json().unwrap()
    };
    let mut view = post(
        "/api/sessions",
        json!({ "link": { "PROLIFIC_PID": format!("p{participant}") } }),
    );
    let events = format!("/api/sessions/{}/events", view["token"].as_str().unwrap());
    let questions = study["questions"].as_array().unwrap();
    while view["screen"] != "end" {
        let event = if view["screen"] == "trial" {
            let k = view["index"].as_u64().unwrap() as usize + participant;
            let inputs: Vec<Value> = questions
                .iter()
                .enumerate()
                .map(|(i, q)| {
                    let value = match q["kind"].as_str().unwrap() {
                        "choice" => {
                            let options = q["options"].as_array().unwrap();
                            json!({ "option": options[k % options.len()]["name"] })
                        }
                        "scale" => {
                            let (min, max) = (q["min"].as_i64().unwrap(), q["max"].as_i64().unwrap());
                            json!({ "point": min + (3 * k as i64 + i as i64) % (max - min + 1) })
                        }
                        _ => json!({ "position": q["min"] }),
                    };
                    json!({ "kind": "answer", "question": i, "value": value, "at_ms": 500.0 + 37.0 * (k % 11) as f64 })
                })
                .collect();
            json!({ "event": "trial", "index": view["index"], "inputs": inputs, "end": { "kind": "continue", "at_ms": 2000.0 } })
        } else {
            json!({ "event": "continue" })
        };
        view = post(&events, event);
    }
    assert_eq!(view["stored"], view["trials"]);
}

#[test]
fn online_sessions_exported_are_reported_like_lab_sessions() {
    let protocol = protocols::miencap().unwrap();
    // Stand-ins for the first two slots cover both conditions' files.
    let (dir, base) = common::study("report", &protocol, "https://x.test/?cc={code}");
    let agent = ureq::Agent::new_with_defaults();
    let study: Value = agent
        .get(format!("{base}/api/study"))
        .call()
        .unwrap()
        .body_mut()
        .read_json()
        .unwrap();
    for participant in 0..4 {
        take_part(&agent, &base, &study, participant);
    }
    let db = study_app::online::db::Database::open(&dir.join("study.sqlite"), &protocol).unwrap();
    let results = dir.join("results");
    let exported = study_app::online::export::export(&db, &protocol, &results).unwrap();
    assert_eq!(exported.sessions, 4);
    let report = analysis::report::run(
        &protocol,
        std::slice::from_ref(&results),
        &analysis::report::ReportOptions::new(dir.join("report")),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(report.participants, 4);
    // The reference schedule: one practice and 91 main trials.
    assert_eq!(report.main_rows, 4 * 91);
    assert_eq!(report.practice_rows_excluded, 4);
    let groups: Vec<usize> = report.participants_by_group.values().copied().collect();
    assert_eq!(
        groups,
        [2, 2],
        "both conditions, balanced: {:?}",
        report.participants_by_group
    );
    let _ = std::fs::remove_dir_all(&dir);
}
