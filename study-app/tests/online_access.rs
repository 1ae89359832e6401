//! Nobody reads what is not theirs: each access rule of the study server, tried and refused —
//! sessions only by their 128-bit token (an unknown or malformed one is refused everywhere),
//! the experimenter's view only with its token, bodies and fields limited, no file outside the
//! stimulus folder (`..`, encoded and double-encoded, backslashes, a symbolic link out of it)
//! and no database or server file served, no IP address stored.
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

mod common;

use serde_json::json;

fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .into()
}

#[test]
fn every_access_rule_refuses_what_it_should() {
    let protocol = protocols::miencap().unwrap();
    let (dir, base) = common::study("access", &protocol, "https://x.test/?cc={code}");
    let agent = agent();
    let status_of = |method: &str, path: &str, body: serde_json::Value| -> u16 {
        let url = format!("{base}{path}");
        let response = match method {
            "GET" => agent.get(url).call().unwrap(),
            _ => agent.post(url).send_json(&body).unwrap(),
        };
        response.status().as_u16()
    };
    // A real session, to have something to protect.
    let mut started = agent
        .post(format!("{base}/api/sessions"))
        .send_json(json!({ "link": { "PROLIFIC_PID": "p" } }))
        .unwrap();
    let view: serde_json::Value = started.body_mut().read_json().unwrap();
    let token = view["token"].as_str().unwrap().to_owned();
    assert_eq!(
        status_of(
            "POST",
            &format!("/api/sessions/{token}/events"),
            json!({ "event": "continue" })
        ),
        200
    );

    // Another token — guessed, malformed or a path — reaches nothing.
    let guessed = "0123456789abcdef0123456789abcdef";
    for token in [guessed, "not-a-token", "..%2f..%2fstudy.sqlite", "0123"] {
        assert_eq!(
            status_of("GET", &format!("/api/sessions/{token}"), json!(null)),
            404,
            "{token}"
        );
        for tail in ["events", "heartbeat", "environment"] {
            let body = match tail {
                "events" => json!({ "event": "continue" }),
                _ => json!({}),
            };
            assert_eq!(
                status_of("POST", &format!("/api/sessions/{token}/{tail}"), body),
                404,
                "{token} {tail}"
            );
        }
        assert_eq!(
            status_of(
                "GET",
                &format!("/api/sessions/{token}/stimuli"),
                json!(null)
            ),
            404,
            "{token}"
        );
    }
    // No listing of sessions (405: only a start is posted there); unknown API paths are not
    // the page.
    assert_eq!(status_of("GET", "/api/sessions", json!(null)), 405);
    for path in ["/api/tokens", "/api/progress/all", "/api"] {
        assert_eq!(status_of("GET", path, json!(null)), 404, "{path}");
    }
    // The experimenter's view needs its token, exactly.
    for header in [
        None,
        Some("Bearer wrong"),
        Some("experimenter-token"),
        Some("Bearer experimenter"),
    ] {
        let mut request = agent.get(format!("{base}/api/progress"));
        if let Some(h) = header {
            request = request.header("Authorization", h);
        }
        assert_eq!(request.call().unwrap().status().as_u16(), 401, "{header:?}");
    }

    // Bodies and fields are limited.
    let huge = "x".repeat(300 * 1024);
    assert_eq!(
        status_of("POST", "/api/sessions", json!({ "link": { "a": huge } })),
        413
    );
    let long = "x".repeat(300);
    assert_eq!(
        status_of(
            "POST",
            "/api/sessions",
            json!({ "link": { "PROLIFIC_PID": long } })
        ),
        410
    );
    let many: serde_json::Map<String, serde_json::Value> =
        (0..40).map(|i| (format!("k{i}"), json!("v"))).collect();
    assert_eq!(
        status_of("POST", "/api/sessions", json!({ "link": many })),
        410
    );
    let fat = json!({ "user_agent": "x".repeat(5000) });
    assert_eq!(
        status_of("POST", &format!("/api/sessions/{token}/environment"), fat),
        410
    );
    assert_eq!(
        status_of(
            "POST",
            &format!("/api/sessions/{token}/events"),
            json!({ "event": "no such event" })
        ),
        422
    );

    // Files: only stimuli, only inside the folder.
    let stimuli = dir.join("stimuli");
    std::fs::write(stimuli.join("copy.sqlite"), b"not for participants").unwrap();
    std::os::unix::fs::symlink(dir.join("study.sqlite"), stimuli.join("escape.png")).unwrap();
    std::os::unix::fs::symlink(&dir, stimuli.join("up")).unwrap();
    for path in [
        "/media/../study.sqlite",
        "/media/%2e%2e/study.sqlite",
        "/media/%252e%252e/study.sqlite",
        "/media/..%2fstudy.sqlite",
        "/media/..%5cstudy.sqlite",
        "/media/images\\..\\..\\study.sqlite",
        "/media/copy.sqlite",
        "/media/manifest.json",
        "/media/escape.png",
        "/media/up/study.sqlite",
        "/media/up/stimuli/manifest.json",
        "/study.sqlite",
        "/app.js/../../study.sqlite",
    ] {
        let mut response = agent.get(format!("{base}{path}")).call().unwrap();
        let body = response.body_mut().read_to_vec().unwrap_or_default();
        let served_db = body.starts_with(b"SQLite format 3") || body == b"not for participants";
        assert!(!served_db, "{path} served a database");
        assert!(response.status().as_u16() == 404 || !served_db, "{path}");
    }

    // No IP address in the database (nor in anything the server wrote).
    let mut written = Vec::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_file() {
            written.extend(std::fs::read(&path).unwrap());
        }
    }
    let text = String::from_utf8_lossy(&written);
    assert!(!text.contains("127.0.0.1"), "an IP address was stored");
    let _ = std::fs::remove_dir_all(&dir);
}
