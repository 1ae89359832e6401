//! The study server over HTTP, driven as the participant page drives it (no browser): a
//! session of the reference protocol from a Prolific-style link through consent,
//! questionnaires, practice, breaks and every trial to the completion redirect; a retried
//! trial stored once, a reload continuing where it was; the export written as the lab writes
//! it; stimuli outside the folder and the progress view without its token refused.
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::{Value, json};

struct Client {
    agent: ureq::Agent,
    base: String,
}

impl Client {
    fn new(base: &str) -> Self {
        Self {
            agent: ureq::Agent::config_builder()
                .http_status_as_error(false)
                .build()
                .into(),
            base: base.to_owned(),
        }
    }

    fn get(&self, path: &str) -> (u16, String) {
        let mut response = self
            .agent
            .get(format!("{}{path}", self.base))
            .call()
            .unwrap();
        (
            response.status().as_u16(),
            response.body_mut().read_to_string().unwrap_or_default(),
        )
    }

    fn post(&self, path: &str, body: &Value) -> (u16, Value) {
        let mut response = self
            .agent
            .post(format!("{}{path}", self.base))
            .send_json(body)
            .unwrap();
        let status = response.status().as_u16();
        (
            status,
            response.body_mut().read_json().unwrap_or(Value::Null),
        )
    }
}

/// The page's answer to one trial: every question answered (a choice's first shown option, a
/// scale's lowest point, a slider's middle) from 600 ms on, Continue at 1.5 s.
fn answers(study: &Value, view: &Value) -> Value {
    let inputs: Vec<Value> = study["questions"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
        .map(|(i, q)| {
            let value = match q["kind"].as_str().unwrap() {
                "choice" => {
                    let order = &view["option_orders"][q["id"].as_str().unwrap()];
                    let first = order
                        .get(0)
                        .cloned()
                        .unwrap_or_else(|| q["options"][0]["name"].clone());
                    json!({ "option": first })
                }
                "scale" => json!({ "point": q["min"] }),
                _ => json!({ "position": (q["min"].as_f64().unwrap() + q["max"].as_f64().unwrap()) / 2.0 }),
            };
            json!({ "kind": "answer", "question": i, "value": value, "at_ms": 600.0 + 100.0 * i as f64 })
        })
        .collect();
    json!({ "event": "trial", "index": view["index"], "inputs": inputs, "end": { "kind": "continue", "at_ms": 1500.0 } })
}

/// The page's entries for a questionnaire: each field's first option, its lowest number, a
/// word.
fn entries(study: &Value, index: usize) -> Value {
    let fields = study["questionnaires"][index]["fields"].as_array().unwrap();
    Value::Array(
        fields
            .iter()
            .map(|f| match f["kind"]["kind"].as_str().unwrap() {
                "choice" => json!({ "choice": f["kind"]["options"][0]["name"] }),
                "multiple" => json!({ "multiple": [f["kind"]["options"][0]["name"]] }),
                "number" => {
                    json!({ "text": f["kind"]["min"].as_f64().unwrap().ceil().to_string() })
                }
                _ => json!({ "text": "online" }),
            })
            .collect(),
    )
}

#[test]
fn a_reference_session_online_stores_every_row_once_and_exports_as_the_lab() {
    let protocol = protocols::miencap().unwrap();
    let (dir, base) = common::study(
        "reference",
        &protocol,
        "https://app.prolific.test/done?cc={code}&pid={PROLIFIC_PID}",
    );
    let client = Client::new(&base);
    let (status, page) = client.get("/?PROLIFIC_PID=p1&STUDY_ID=s&SESSION_ID=x");
    assert_eq!(status, 200);
    assert!(page.contains("/app.js"), "{page}");
    let study: Value = serde_json::from_str(&client.get("/api/study").1).unwrap();
    let link = json!({ "link": { "PROLIFIC_PID": "p1", "STUDY_ID": "s", "SESSION_ID": "x" } });
    let (status, mut view) = client.post("/api/sessions", &link);
    assert_eq!(status, 200, "{view}");
    let token = view["token"].as_str().unwrap().to_owned();
    assert_eq!(token.len(), 32);
    assert_eq!(view["screen"], "consent");
    // The same participant's link again finds their session.
    let (_, again) = client.post("/api/sessions", &link);
    assert_eq!(again["token"], token.as_str());
    let events = format!("/api/sessions/{token}/events");
    let total = view["trials"].as_u64().unwrap() as usize;
    let mut screens = BTreeMap::<String, usize>::new();
    let mut steps = 0;
    while view["screen"] != "end" {
        steps += 1;
        assert!(steps < 1000, "stuck on {view}");
        *screens
            .entry(view["screen"].as_str().unwrap().to_owned())
            .or_default() += 1;
        let event = page_event(&study, &view);
        let (status, next) = client.post(&events, &event);
        assert_eq!(status, 200, "{event} → {next}");
        if view["screen"] == "trial" {
            let index = view["index"].as_u64().unwrap();
            assert_eq!(
                next["stored"].as_u64().unwrap(),
                index + 1,
                "the row is stored before the answer"
            );
            if index == 5 {
                // The same trial sent again (a retry after a lost answer): acknowledged, stored once.
                let (status, retried) = client.post(&events, &event);
                assert_eq!(status, 200);
                assert_eq!(retried["stored"], next["stored"]);
                // A reload: the page continues at the same trial.
                let (status, resumed) = client.get(&format!("/api/sessions/{token}"));
                assert_eq!(status, 200);
                let resumed: Value = serde_json::from_str(&resumed).unwrap();
                assert_eq!(resumed["screen"], next["screen"]);
                assert_eq!(resumed["index"], next["index"]);
            }
        }
        view = next;
    }
    assert_eq!(view["stored"].as_u64().unwrap() as usize, total);
    assert_eq!(screens["trial"], total);
    assert_eq!(
        view["redirect"], "https://app.prolific.test/done?cc=C0MPLETE&pid=p1",
        "the redirect, once every row is held"
    );

    // The experimenter's view needs its token.
    let (status, _) = client.get("/api/progress");
    assert_eq!(status, 401);
    let mut progress = client
        .agent
        .get(format!("{base}/api/progress"))
        .header("Authorization", "Bearer experimenter-token")
        .call()
        .unwrap();
    let counts: Value = progress.body_mut().read_json().unwrap();
    assert_eq!(counts["completed"], 1, "{counts}");

    // Stimuli: served from the folder, nothing outside it.
    let schedule_file = protocols::schedule(&protocol, protocol.randomization.seed, 0)
        .unwrap()
        .trials[0]
        .stim_file
        .clone();
    assert_eq!(client.get(&format!("/media/{schedule_file}")).0, 200);
    for path in [
        "/media/../study.sqlite",
        "/media/%2e%2e/study.sqlite",
        "/media/manifest.json",
        "/media/..%2fstudy.sqlite",
    ] {
        assert_eq!(client.get(path).0, 404, "{path}");
    }

    // The export: the lab's layout, the lab's header, every row once.
    let results = dir.join("results");
    let db = study_app::online::db::Database::open(&dir.join("study.sqlite"), &protocol).unwrap();
    let exported = study_app::online::export::export(&db, &protocol, &results).unwrap();
    assert_eq!((exported.sessions, exported.rows), (1, total));
    let lab = dir.join("lab");
    study_app::simulate::simulate(
        &protocol,
        &lab,
        1,
        protocol.randomization.seed,
        std::time::Duration::ZERO,
        None,
    )
    .unwrap();
    let trials_csv = |root: &Path, id: &str| {
        root.join(&protocol.study.id)
            .join(format!("sub-{id}"))
            .join(format!("sub-{id}_ses-1_trials.csv"))
    };
    let online_csv = std::fs::read_to_string(trials_csv(&results, "W0001")).unwrap();
    let lab_csv = std::fs::read_to_string(trials_csv(&lab, "S01")).unwrap();
    assert_eq!(
        online_csv.lines().next(),
        lab_csv.lines().next(),
        "the lab's header"
    );
    let rows = protocols::record::rows_by_column(&online_csv).unwrap();
    assert_eq!(rows.len(), total);
    assert!(rows.iter().all(|r| r["participant_id"] == "W0001"));
    let table = std::fs::read_to_string(&exported.table).unwrap();
    assert!(table.contains("W0001\t1\tcompleted"), "{table}");
    // Exported again: nothing new, nothing written twice.
    let again = study_app::online::export::export(&db, &protocol, &results).unwrap();
    assert_eq!((again.sessions, again.rows), (0, 0));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The page's answer to a view: the screen's button, a questionnaire's entries, a trial.
fn page_event(study: &Value, view: &Value) -> Value {
    match view["screen"].as_str().unwrap() {
        "questionnaire" => {
            json!({ "event": "questionnaire", "index": view["index"], "entries": entries(study, view["index"].as_u64().unwrap() as usize) })
        }
        "trial" => answers(study, view),
        _ => json!({ "event": "continue" }),
    }
}

/// Every screen of a session through the API, as the page answers them (each event through
/// `edit` first), from `view` to the end.
fn complete_with(
    client: &Client,
    study: &Value,
    token: &str,
    mut view: Value,
    mut edit: impl FnMut(&Value, &mut Value),
) -> Value {
    let events = format!("/api/sessions/{token}/events");
    for _ in 0..1000 {
        if view["screen"] == "end" {
            return view;
        }
        let mut event = page_event(study, &view);
        edit(&view, &mut event);
        let (status, next) = client.post(&events, &event);
        assert_eq!(status, 200, "{event} → {next}");
        view = next;
    }
    panic!("the session did not end: {view}");
}

fn complete(client: &Client, study: &Value, token: &str, view: Value) -> Value {
    complete_with(client, study, token, view, |_, _| {})
}

#[test]
fn a_declined_consent_gets_its_code_and_questionnaires_reach_participants_tsv() {
    let dir = common::temp("questionnaires");
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../protocols/examples");
    let text = std::fs::read_to_string(examples.join("style-questionnaires.toml")).unwrap();
    // The protocol's own decline button (in its language; none by default).
    let text = text.replacen("[texts]\n", "[texts]\ndecline = \"No, thank you\"\n", 1);
    std::fs::write(dir.join("protocol.toml"), text).unwrap();
    let protocol = protocols::load(&dir.join("protocol.toml")).unwrap();
    assert_eq!(protocol.texts.decline.as_deref(), Some("No, thank you"));
    common::write_stimuli(&dir.join("stimuli"), &protocol, 2);
    let base = common::serve(
        protocol.clone(),
        &dir.join("stimuli"),
        &dir.join("study.sqlite"),
        "https://app.prolific.test/done?cc={code}",
    );
    let client = Client::new(&base);
    let study: Value = serde_json::from_str(&client.get("/api/study").1).unwrap();
    assert_eq!(study["texts"]["decline"], "No, thank you");
    // One participant declines: nothing stored, the declined code.
    let (_, view) = client.post(
        "/api/sessions",
        &json!({ "link": { "PROLIFIC_PID": "no" } }),
    );
    let declined = view["token"].as_str().unwrap().to_owned();
    let (status, closed) = client.post(
        &format!("/api/sessions/{declined}/events"),
        &json!({ "event": "decline" }),
    );
    assert_eq!(status, 200, "{closed}");
    assert_eq!(closed["screen"], "closed");
    assert_eq!(
        closed["redirect"],
        "https://app.prolific.test/done?cc=D3CLINED"
    );
    // Another takes part, questionnaires and all.
    let (_, view) = client.post(
        "/api/sessions",
        &json!({ "link": { "PROLIFIC_PID": "yes" } }),
    );
    let token = view["token"].as_str().unwrap().to_owned();
    let end = complete(&client, &study, &token, view);
    assert_eq!(
        end["redirect"],
        "https://app.prolific.test/done?cc=C0MPLETE"
    );
    let db = study_app::online::db::Database::open(&dir.join("study.sqlite"), &protocol).unwrap();
    let results = dir.join("results");
    let exported = study_app::online::export::export(&db, &protocol, &results).unwrap();
    assert_eq!((exported.sessions, exported.empty), (1, 1));
    let participants =
        std::fs::read_to_string(results.join(&protocol.study.id).join("participants.tsv")).unwrap();
    let header: Vec<&str> = participants.lines().next().unwrap().split('\t').collect();
    assert_eq!(header.last(), Some(&"online"), "{participants}");
    let row = participants
        .lines()
        .find(|l| l.starts_with("sub-W0002"))
        .unwrap();
    assert!(row.ends_with("\t1"), "{row}");
    let table = std::fs::read_to_string(&exported.table).unwrap();
    assert!(table.contains("W0001\t1\tdeclined"), "{table}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_session_failing_the_attention_checks_gets_the_failed_code() {
    let dir = common::temp("attention");
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../protocols/examples");
    let protocol = protocols::load(&examples.join("catch-trials.toml")).unwrap();
    let rule = protocol.report.exclusions.attention.clone().unwrap();
    common::write_stimuli(&dir.join("stimuli"), &protocol, 2);
    let base = common::serve(
        protocol.clone(),
        &dir.join("stimuli"),
        &dir.join("study.sqlite"),
        "https://app.prolific.test/done?cc={code}",
    );
    let client = Client::new(&base);
    let db = study_app::online::db::Database::open(&dir.join("study.sqlite"), &protocol).unwrap();
    let q = protocol
        .questions
        .iter()
        .position(|q| q.id == rule.question)
        .unwrap();
    let options = protocol.questions[q].option_names();
    // Attentive answers the checks right, inattentive always wrong; every other answer as the page.
    for (pid, attentive, code) in [("a", true, "C0MPLETE"), ("b", false, "FA1LED")] {
        let (_, view) = client.post("/api/sessions", &json!({ "link": { "PROLIFIC_PID": pid } }));
        let token = view["token"].as_str().unwrap().to_owned();
        let schedule = db.session(&token).unwrap().unwrap().schedule;
        let study: Value = serde_json::from_str(&client.get("/api/study").1).unwrap();
        let view = complete_with(&client, &study, &token, view, |view, event| {
            if view["screen"] == "trial" {
                let trial = &schedule.trials[view["index"].as_u64().unwrap() as usize];
                let right = trial.levels.get("emotion").cloned().unwrap_or_default();
                let wrong = options.iter().find(|o| **o != right).unwrap().clone();
                event["inputs"][q]["value"] =
                    json!({ "option": if attentive { right } else { wrong } });
            }
        });
        assert_eq!(
            view["redirect"],
            format!("https://app.prolific.test/done?cc={code}"),
            "{pid}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn stimuli_are_served_in_ranges_with_etags_and_every_response_is_isolated() {
    let protocol = protocols::miencap().unwrap();
    let (dir, base) = common::study("media", &protocol, "https://x.test/?cc={code}");
    let client = Client::new(&base);
    // Cross-origin isolation (a 5 µs clock on the page) and a content security policy.
    let page = client.agent.get(format!("{base}/")).call().unwrap();
    for (name, value) in [
        ("cross-origin-opener-policy", "same-origin"),
        ("cross-origin-embedder-policy", "require-corp"),
    ] {
        assert_eq!(page.headers()[name], value);
    }
    assert!(
        page.headers()["content-security-policy"]
            .to_str()
            .unwrap()
            .contains("default-src 'self'")
    );
    // A clip in a range: 206, the right bytes, its length; its manifest hash as the ETag.
    let schedule = protocols::schedule(&protocol, protocol.randomization.seed, 1).unwrap();
    let clip = schedule
        .trials
        .iter()
        .find(|t| t.stim_file.ends_with(".mp4"))
        .unwrap()
        .stim_file
        .clone();
    let bytes = std::fs::read(dir.join("stimuli").join(&clip)).unwrap();
    let mut part = client
        .agent
        .get(format!("{base}/media/{clip}"))
        .header("Range", "bytes=100-199")
        .call()
        .unwrap();
    assert_eq!(part.status().as_u16(), 206);
    assert_eq!(
        part.headers()["content-range"].to_str().unwrap(),
        format!("bytes 100-199/{}", bytes.len())
    );
    let etag = part.headers()["etag"].to_str().unwrap().to_owned();
    assert_eq!(
        etag,
        format!(
            "\"{}\"",
            study_app::hash::sha256_file(&dir.join("stimuli").join(&clip)).unwrap()
        )
    );
    let body = part.body_mut().read_to_vec().unwrap();
    assert_eq!(body, bytes[100..200]);
    let beyond = client
        .agent
        .get(format!("{base}/media/{clip}"))
        .header("Range", format!("bytes={}-", bytes.len()))
        .call()
        .unwrap();
    assert_eq!(beyond.status().as_u16(), 416);
    let cached = client
        .agent
        .get(format!("{base}/media/{clip}"))
        .header("If-None-Match", &etag)
        .call()
        .unwrap();
    assert_eq!(cached.status().as_u16(), 304);
    // A clip trial's frame log (as the page reports it) fills the row's frame columns, and the
    // export lists its frames and what happened to the page.
    // The first participant takes slot 0 (images); the second, slot 1, sees clips.
    client.post("/api/sessions", &json!({ "link": { "PROLIFIC_PID": "a" } }));
    let (_, view) = client.post("/api/sessions", &json!({ "link": { "PROLIFIC_PID": "b" } }));
    let video = view["token"].as_str().unwrap().to_owned();
    let (status, to_load) = client.get(&format!("/api/sessions/{video}/stimuli"));
    assert_eq!(status, 200);
    let to_load: Vec<String> = serde_json::from_str(&to_load).unwrap();
    assert!(to_load.iter().any(|u| u.ends_with(".mp4")), "{to_load:?}");
    let study: Value = serde_json::from_str(&client.get("/api/study").1).unwrap();
    let (status, _) = client.post(
        &format!("/api/sessions/{video}/environment"),
        &json!({ "user_agent": "test", "refresh_hz": 60.0 }),
    );
    assert_eq!(status, 204);
    complete_with(&client, &study, &video, view, |view, event| {
        if view["screen"] == "trial" && view["stimuli"][0]["clip"] == true {
            assert_eq!(view["stimuli"][0]["frames"], 8);
            event["frames"] =
                json!({ "expected": 8, "presented": 7, "log": [[0, 16.7, 0.0], [1, 58.3, 41.7]] });
            event["page_events"] = json!([{ "kind": "hidden", "at_ms": 700.0 }, { "kind": "visible", "at_ms": 900.0 }]);
        }
    });
    let db = study_app::online::db::Database::open(&dir.join("study.sqlite"), &protocol).unwrap();
    let rows = db.trials(&video).unwrap();
    let main_clip = rows.iter().find(|r| r.stim_file.ends_with(".mp4")).unwrap();
    assert_eq!(
        (main_clip.frames_expected, main_clip.frames_presented),
        (8, Some(7))
    );
    let results = dir.join("results");
    study_app::online::export::export(&db, &protocol, &results).unwrap();
    let study_dir = results.join(&protocol.study.id);
    let frames = std::fs::read_to_string(study_dir.join("online_frames.tsv")).unwrap();
    assert!(
        frames
            .lines()
            .any(|l| l.starts_with("W0002\t") && l.ends_with("\t1\t58.300\t41.700\t16.600")),
        "{frames}"
    );
    let happenings = std::fs::read_to_string(study_dir.join("online_events.tsv")).unwrap();
    assert!(happenings.contains("\thidden\t700.000"), "{happenings}");
    let sessions = std::fs::read_to_string(study_dir.join("online_sessions.tsv")).unwrap();
    assert!(sessions.contains("\"refresh_hz\":60.0"), "{sessions}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn paired_trials_run_online_side_by_side_and_one_after_the_other() {
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../protocols/examples");
    let text = std::fs::read_to_string(examples.join("ab-preference.toml")).unwrap();
    let sequential = common::sequential_ab_preference();
    for (name, text, gap) in [
        ("side", text.clone(), None),
        ("sequential", sequential, Some(0.3)),
    ] {
        let dir = common::temp(&format!("pairs-{name}"));
        std::fs::write(dir.join("protocol.toml"), &text).unwrap();
        let protocol = protocols::load(&dir.join("protocol.toml")).unwrap();
        common::write_stimuli(&dir.join("stimuli"), &protocol, 2);
        let base = common::serve(
            protocol.clone(),
            &dir.join("stimuli"),
            &dir.join("study.sqlite"),
            "https://x.test/?cc={code}",
        );
        let client = Client::new(&base);
        let study: Value = serde_json::from_str(&client.get("/api/study").1).unwrap();
        let (_, view) = client.post(
            "/api/sessions",
            &json!({ "link": { "PROLIFIC_PID": name } }),
        );
        let token = view["token"].as_str().unwrap().to_owned();
        let mut pairs_seen = 0;
        let end = complete_with(&client, &study, &token, view, |view, _| {
            if view["screen"] == "trial" {
                assert_eq!(
                    view["stimuli"].as_array().unwrap().len(),
                    2,
                    "{name}: both members"
                );
                assert_eq!(view["pair"]["sequential_gap_s"], json!(gap), "{name}");
                pairs_seen += 1;
            }
        });
        assert_eq!(end["stored"], end["trials"]);
        let db =
            study_app::online::db::Database::open(&dir.join("study.sqlite"), &protocol).unwrap();
        let rows = db.trials(&token).unwrap();
        assert_eq!(rows.len(), pairs_seen);
        assert!(
            rows.iter().all(|r| r.pair.is_some()),
            "{name}: every row a pair's"
        );
        // The preference is stored as the place chosen, as in the lab.
        let preference = protocol
            .questions
            .iter()
            .position(|q| q.preference.is_some())
            .unwrap();
        assert!(
            rows.iter().all(|r| r.responses[preference].is_some()),
            "{name}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn odd_page_events_do_no_harm() {
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../protocols/examples");
    let protocol = protocols::load(&examples.join("style-questionnaires.toml")).unwrap();
    let (dir, base) = common::study("odd", &protocol, "https://x.test/?cc={code}");
    let client = Client::new(&base);
    let study: Value = serde_json::from_str(&client.get("/api/study").1).unwrap();
    let (_, view) = client.post(
        "/api/sessions",
        &json!({ "link": { "PROLIFIC_PID": "odd" } }),
    );
    let token = view["token"].as_str().unwrap().to_owned();
    let events = format!("/api/sessions/{token}/events");
    let mut view = view;
    let mut checked = (false, false);
    for _ in 0..200 {
        match view["screen"].as_str().unwrap() {
            "end" => break,
            "questionnaire" if !checked.0 => {
                // A blank page: 200, the form back with a problem per required field.
                let fields =
                    study["questionnaires"][view["index"].as_u64().unwrap() as usize]["fields"]
                        .as_array()
                        .unwrap()
                        .len();
                let blank: Vec<Value> = (0..fields).map(|_| json!({ "text": "" })).collect();
                let (status, again) = client.post(
                    &events,
                    &json!({ "event": "questionnaire", "index": view["index"], "entries": blank }),
                );
                assert_eq!(status, 200, "{again}");
                assert_eq!(again["screen"], "questionnaire");
                assert!(!again["problems"].as_array().unwrap().is_empty(), "{again}");
                checked.0 = true;
                view = again;
                continue;
            }
            "trial" if !checked.1 => {
                // A time past any date: refused, and the server goes on serving this session.
                let mut event = answers(&study, &view);
                event["end"]["at_ms"] = json!(1e15);
                let (status, _) = client.post(&events, &event);
                assert_eq!(status, 422);
                // Escape (the lab's call for the experimenter) does not pause an online trial.
                let mut event = answers(&study, &view);
                event["inputs"]
                    .as_array_mut()
                    .unwrap()
                    .insert(0, json!({ "kind": "key", "key": "escape", "at_ms": 100.0 }));
                let (status, next) = client.post(&events, &event);
                assert_eq!(status, 200, "{next}");
                assert_eq!(
                    next["stored"].as_u64().unwrap(),
                    view["index"].as_u64().unwrap() + 1
                );
                // The page behind (the same continue twice): 409 with the session's screen.
                let (status, stale) = client.post(&events, &json!({ "event": "continue" }));
                if next["screen"] == "trial" {
                    assert_eq!(status, 409);
                    assert_eq!(stale["view"]["index"], next["index"], "{stale}");
                }
                checked.1 = true;
                view = next;
                continue;
            }
            _ => {}
        }
        // Any other screen: one step as the page takes it.
        let event = page_event(&study, &view);
        let (status, next) = client.post(&events, &event);
        assert_eq!(status, 200, "{next}");
        view = next;
    }
    assert!(checked.0 && checked.1);
    assert_eq!(view["screen"], "end");
    // A declined session stays closed when a restarted server rebuilds it.
    let (_, declined) = client.post(
        "/api/sessions",
        &json!({ "link": { "PROLIFIC_PID": "no" } }),
    );
    let no = declined["token"].as_str().unwrap().to_owned();
    client.post(
        &format!("/api/sessions/{no}/events"),
        &json!({ "event": "decline" }),
    );
    let restarted = common::serve(
        protocol.clone(),
        &dir.join("stimuli"),
        &dir.join("study.sqlite"),
        "https://x.test/?cc={code}",
    );
    let (status, after) = Client::new(&restarted).get(&format!("/api/sessions/{no}"));
    assert_eq!(status, 200);
    let after: Value = serde_json::from_str(&after).unwrap();
    assert_eq!(after["screen"], "closed", "{after}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_session_on_its_last_questionnaire_is_exported_once_it_has_answered() {
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../protocols/examples");
    let protocol = protocols::load(&examples.join("style-questionnaires.toml")).unwrap();
    let after = protocol
        .questionnaires
        .iter()
        .position(|q| q.when == protocols::questionnaire::When::After)
        .unwrap();
    let (dir, base) = common::study("after", &protocol, "https://x.test/?cc={code}");
    let client = Client::new(&base);
    let study: Value = serde_json::from_str(&client.get("/api/study").1).unwrap();
    let (_, mut view) = client.post(
        "/api/sessions",
        &json!({ "link": { "PROLIFIC_PID": "late" } }),
    );
    let token = view["token"].as_str().unwrap().to_owned();
    let events = format!("/api/sessions/{token}/events");
    // Up to the `after` questionnaire, every trial stored.
    while !(view["screen"] == "questionnaire" && view["index"] == after) {
        let (status, next) = client.post(&events, &page_event(&study, &view));
        assert_eq!(status, 200, "{next}");
        view = next;
    }
    assert_eq!(view["stored"], view["trials"]);
    let db = study_app::online::db::Database::open(&dir.join("study.sqlite"), &protocol).unwrap();
    let results = dir.join("results");
    let first = study_app::online::export::export(&db, &protocol, &results).unwrap();
    assert_eq!(
        (first.sessions, first.waiting),
        (0, 1),
        "it waits for its last page"
    );
    complete(&client, &study, &token, view);
    let second = study_app::online::export::export(&db, &protocol, &results).unwrap();
    assert_eq!((second.sessions, second.waiting), (1, 0));
    let answers = std::fs::read_to_string(
        results
            .join(&protocol.study.id)
            .join("sub-W0001/sub-W0001_ses-1_questionnaire.csv"),
    )
    .unwrap();
    assert!(
        answers.contains(&protocol.questionnaires[after].id),
        "{answers}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
