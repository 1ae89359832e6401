//! The participant page in a real headless Chromium (Debian's `chromium` and
//! `chromium-driver`, through WebDriver): the reference protocol and four protocols of other
//! shapes — a Chinese one with a fixation cross, looping clips and a response window, and one
//! with questionnaires before and after — each from a Prolific-style link through every
//! screen, by keyboard and by mouse, to the completion redirect; a reload mid-study continues
//! at the same trial. The exported rows are then those of the lab (`online.rs` checks the
//! export's header); here every trial is stored once. Screenshots of the consent, a trial and
//! the Chinese page go to `<temp>/mien-browser-shots/`. An A/B preference protocol (clips
//! side by side, and one after the other; a preference with ties) runs the same way.
//!
//! Needs `/usr/bin/chromium` and `/usr/bin/chromedriver` when the tests are built; without
//! them the test is ignored, and says why.
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use serde_json::{Value, json};

/// A Chromium driven through chromedriver's WebDriver HTTP API.
struct Browser {
    agent: ureq::Agent,
    url: String,
    driver: std::process::Child,
}

impl Browser {
    fn start() -> Self {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let driver = std::process::Command::new("/usr/bin/chromedriver")
            .arg(format!("--port={port}"))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .build()
            .into();
        let base = format!("http://127.0.0.1:{port}");
        let started = Instant::now();
        while agent.get(format!("{base}/status")).call().is_err() {
            assert!(
                started.elapsed() < Duration::from_secs(20),
                "chromedriver did not start"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        let capabilities = json!({ "capabilities": { "alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {
                "binary": "/usr/bin/chromium",
                // As root (CI) Chromium needs --no-sandbox.
                "args": ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                         "--window-size=1100,900", "--autoplay-policy=no-user-gesture-required"]
            }
        }}});
        let mut response = agent
            .post(format!("{base}/session"))
            .send_json(&capabilities)
            .unwrap();
        let body: Value = response.body_mut().read_json().unwrap();
        let id = body["value"]["sessionId"]
            .as_str()
            .unwrap_or_else(|| panic!("{body}"))
            .to_owned();
        Self {
            agent,
            url: format!("{base}/session/{id}"),
            driver,
        }
    }

    fn command(&self, method: &str, path: &str, body: Value) -> Value {
        let url = format!("{}{path}", self.url);
        let mut response = match method {
            "GET" => self.agent.get(url).call().unwrap(),
            "DELETE_WINDOW" => self.agent.delete(url).call().unwrap(),
            _ => self.agent.post(url).send_json(&body).unwrap(),
        };
        let body: Value = response.body_mut().read_json().unwrap_or(Value::Null);
        body["value"].clone()
    }

    fn open(&self, url: &str) {
        self.command("POST", "/url", json!({ "url": url }));
    }

    fn script(&self, script: &str) -> Value {
        self.command(
            "POST",
            "/execute/sync",
            json!({ "script": script, "args": [] }),
        )
    }

    /// Keys typed to the page (WebDriver's key codes: "\u{E007}" is Enter).
    fn keys(&self, keys: &str) {
        let mut actions = Vec::new();
        for key in keys.chars() {
            actions.push(json!({ "type": "keyDown", "value": key.to_string() }));
            actions.push(json!({ "type": "keyUp", "value": key.to_string() }));
        }
        self.command(
            "POST",
            "/actions",
            json!({ "actions": [{ "type": "key", "id": "keyboard", "actions": actions }] }),
        );
    }

    /// A mouse click on the `n`-th element `css` matches.
    fn click(&self, css: &str, n: usize) {
        let elements = self.command(
            "POST",
            "/elements",
            json!({ "using": "css selector", "value": css }),
        );
        let element = &elements[n];
        let id = element
            .as_object()
            .and_then(|o| o.values().next())
            .and_then(Value::as_str);
        let id = id.unwrap_or_else(|| panic!("no element {css} #{n}: {elements}"));
        self.command("POST", &format!("/element/{id}/click"), json!({}));
    }

    fn type_into(&self, css: &str, n: usize, text: &str) {
        let elements = self.command(
            "POST",
            "/elements",
            json!({ "using": "css selector", "value": css }),
        );
        let id = elements[n]
            .as_object()
            .and_then(|o| o.values().next())
            .and_then(Value::as_str)
            .unwrap();
        self.command(
            "POST",
            &format!("/element/{id}/value"),
            json!({ "text": text }),
        );
    }

    fn screenshot(&self, path: &Path) {
        use base64::Engine;
        let data = self.command("GET", "/screenshot", json!(null));
        let png = base64::engine::general_purpose::STANDARD
            .decode(data.as_str().unwrap())
            .unwrap();
        std::fs::write(path, png).unwrap();
    }

    /// Opens a new tab, shows it a moment, closes it and comes back.
    fn switch_tab_and_back(&self) {
        let original = self.command("GET", "/window", json!(null));
        let tab = self.command("POST", "/window/new", json!({ "type": "tab" }));
        self.command("POST", "/window", json!({ "handle": tab["handle"] }));
        std::thread::sleep(Duration::from_millis(300));
        self.command("DELETE_WINDOW", "/window", json!(null));
        self.command("POST", "/window", json!({ "handle": original }));
        std::thread::sleep(Duration::from_millis(100));
    }

    fn current_href(&self) -> String {
        self.script("return location.href")
            .as_str()
            .unwrap_or_default()
            .to_owned()
    }

    fn refresh(&self) {
        self.command("POST", "/refresh", json!({}));
    }

    /// Waits until `script` returns something truthy, and returns it.
    fn until(&self, script: &str, what: &str) -> Value {
        let started = Instant::now();
        loop {
            let value = self.script(script);
            if !(value.is_null() || value == json!(false) || value == json!("")) {
                return value;
            }
            assert!(
                started.elapsed() < Duration::from_secs(30),
                "waited for {what}: {}",
                self.script("return document.body.innerText")
            );
            std::thread::sleep(Duration::from_millis(30));
        }
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.agent.delete(&self.url).call();
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

/// Runs one whole session of the page at `base` from a Prolific-style link: screens by Enter
/// and by click in turn, questionnaires filled in by mouse and keyboard, each trial answered
/// by digit keys or clicks in turn, a reload at trial `reload_at`. Returns the trials seen.
fn run_session(
    browser: &Browser,
    protocol: &protocols::Protocol,
    base: &str,
    pid: &str,
    reload_at: usize,
    shots: Option<(&Path, &str)>,
) -> usize {
    browser.open(&format!(
        "{base}/?PROLIFIC_PID={pid}&STUDY_ID=study1&SESSION_ID=s{pid}"
    ));
    let mut trials = std::collections::BTreeSet::new();
    let mut reloaded = false;
    let mut turn = 0usize;
    let started = Instant::now();
    loop {
        assert!(
            started.elapsed() < Duration::from_secs(240),
            "the session took too long"
        );
        let screen = browser.until("return document.body.dataset.screen", "a screen");
        let screen = screen.as_str().unwrap().to_owned();
        turn += 1;
        match screen.as_str() {
            "end" => {
                let done = browser.until(
                    "return location.search.includes('cc=') && location.href",
                    "the redirect",
                );
                assert!(
                    done.as_str().unwrap().contains(&format!("pid={pid}")),
                    "{done}"
                );
                return trials.len();
            }
            "consent" | "instructions" | "after_practice" | "break" => {
                if screen == "consent"
                    && let Some(dir) = shots
                {
                    browser.screenshot(&dir.0.join(format!("{}consent.png", dir.1)));
                }
                let before = browser.script("return document.querySelector('main').innerText");
                if turn.is_multiple_of(2) {
                    browser.keys("\u{E007}");
                } else {
                    browser.click("main button", 0);
                }
                // Wait for the next screen (Enter is refused for the first half second).
                let waited = Instant::now();
                while browser.script("return document.querySelector('main').innerText") == before
                    && waited.elapsed() < Duration::from_secs(5)
                {
                    std::thread::sleep(Duration::from_millis(50));
                    if waited.elapsed() > Duration::from_millis(800) && turn.is_multiple_of(2) {
                        browser.keys("\u{E007}");
                    }
                }
            }
            "questionnaire" => {
                use protocols::questionnaire::FieldKind;
                let index: usize = browser
                    .script("return document.body.dataset.index")
                    .as_str()
                    .unwrap()
                    .parse()
                    .unwrap();
                // Each field's first input among the page's, then a click or typing into it.
                let first = browser.script("const all = [...document.querySelectorAll('.field input')]; return [...document.querySelectorAll('.field')].map(f => all.indexOf(f.querySelector('input')))");
                for (field, at) in protocol.questionnaires[index]
                    .fields
                    .iter()
                    .zip(first.as_array().unwrap())
                {
                    let at = at.as_u64().unwrap() as usize;
                    match &field.kind {
                        FieldKind::Number { min, .. } => {
                            browser.type_into(".field input", at, &min.ceil().to_string())
                        }
                        FieldKind::Text { .. } => browser.type_into(".field input", at, "online"),
                        FieldKind::Choice { .. } | FieldKind::Multiple { .. } => {
                            browser.click(".field input", at)
                        }
                    }
                }
                browser.click("main > div:last-child button", 0);
                browser.until(&format!("return document.body.dataset.index !== '{index}' || document.body.dataset.screen !== 'questionnaire'"), "the next screen");
            }
            "trial" => {
                let index: usize = browser
                    .script("return document.body.dataset.index")
                    .as_str()
                    .unwrap()
                    .parse()
                    .unwrap();
                browser.until(
                    "return document.body.dataset.phase === 'answer'",
                    "the onset",
                );
                if index == 1
                    && let Some(dir) = shots
                {
                    browser.screenshot(&dir.0.join(format!("{}trial.png", dir.1)));
                }
                // A clip's first pass (the stand-ins' 8 frames) before answering, so its frame
                // log covers it; on trial 4 the participant switches to another tab and back.
                if browser.script("return !!document.querySelector('.stage video')") == json!(true)
                {
                    std::thread::sleep(Duration::from_millis(450));
                }
                if index == 4 {
                    browser.switch_tab_and_back();
                }
                if index == reload_at && !reloaded {
                    reloaded = true;
                    browser.refresh();
                    let again = browser.until("return document.body.dataset.screen === 'trial' && document.body.dataset.index", "the resumed trial");
                    assert_eq!(
                        again.as_str().unwrap(),
                        index.to_string(),
                        "a reload continues at the same trial"
                    );
                    continue;
                }
                trials.insert(index);
                // Per question: a slider, or its first button among the page's and its key.
                let questions = browser.script("const all = [...document.querySelectorAll('.question button')]; return [...document.querySelectorAll('.question')].map(q => q.querySelector('input[type=range]') ? null : [all.indexOf(q.querySelector('button')), (q.querySelector('.key') || {}).textContent || ''])");
                for question in questions.as_array().unwrap() {
                    match question.as_array() {
                        None => browser.click(".question input[type=range]", 0),
                        Some(button) => {
                            let key = button[1].as_str().unwrap().trim_matches(['[', ']']);
                            if index.is_multiple_of(2) && !key.is_empty() {
                                // Key names as WebDriver types them (arrows are codes).
                                let typed = match key {
                                    "left" => "\u{E012}",
                                    "right" => "\u{E014}",
                                    "up" => "\u{E013}",
                                    "down" => "\u{E015}",
                                    "space" => " ",
                                    other => other,
                                };
                                browser.keys(typed);
                            } else {
                                browser.click(
                                    ".question button",
                                    button[0].as_u64().unwrap() as usize,
                                );
                            }
                        }
                    }
                }
                if index.is_multiple_of(2) {
                    browser.keys("\u{E007}");
                } else {
                    browser.click("main > div:last-child > div:last-child button", 0);
                }
                browser.until(&format!("return document.body.dataset.index !== '{index}' || document.body.dataset.screen !== 'trial'"), "the next screen");
            }
            other => panic!("unexpected screen {other}"),
        }
    }
}

#[test]
#[cfg_attr(
    not(chromium),
    ignore = "needs Debian's chromium and chromium-driver (/usr/bin/chromedriver) when the tests are built"
)]
fn the_page_runs_five_protocols_in_chromium_from_link_to_redirect() {
    let shots = std::env::temp_dir().join("mien-browser-shots");
    std::fs::create_dir_all(&shots).unwrap();
    let browser = Browser::start();
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../protocols/examples");
    for (name, protocol, reload_at) in [
        ("reference", protocols::miencap().unwrap(), 3),
        (
            "zh",
            protocols::load(&examples.join("zh-expression.toml")).unwrap(),
            2,
        ),
        (
            "questionnaires",
            protocols::load(&examples.join("style-questionnaires.toml")).unwrap(),
            2,
        ),
        (
            "pairs",
            protocols::load(&examples.join("ab-preference.toml")).unwrap(),
            2,
        ),
        (
            "sequential",
            {
                let dir = common::temp("browser-sequential-protocol");
                std::fs::write(
                    dir.join("protocol.toml"),
                    common::sequential_ab_preference(),
                )
                .unwrap();
                protocols::load(&dir.join("protocol.toml")).unwrap()
            },
            2,
        ),
    ] {
        let dir = common::temp(&format!("browser-{name}"));
        common::write_stimuli(&dir.join("stimuli"), &protocol, 2);
        let base = common::serve(
            protocol.clone(),
            &dir.join("stimuli"),
            &dir.join("study.sqlite"),
            "/api/study?cc={code}&pid={PROLIFIC_PID}",
        );
        let seen = run_session(
            &browser,
            &protocol,
            &base,
            &format!("{name}1"),
            reload_at,
            match name {
                "reference" => Some((shots.as_path(), "")),
                "pairs" | "sequential" => Some((shots.as_path(), name)),
                _ => None,
            },
        );
        if name == "zh" {
            // The Chinese page, in the protocol's own font.
            browser.open(&format!("{base}/?PROLIFIC_PID=zh2"));
            browser.until(
                "return document.body.dataset.screen === 'consent'",
                "the consent",
            );
            browser.screenshot(&shots.join("chinese.png"));
        }
        if name == "zh" {
            // From inside the page: a clip in a byte range (206, the right length), and a
            // cross-origin isolated page (its clock resolves 5 µs).
            let clip = protocols::schedule(&protocol, protocol.randomization.seed, 0)
                .unwrap()
                .trials[0]
                .stim_file
                .clone();
            let length = std::fs::metadata(dir.join("stimuli").join(&clip))
                .unwrap()
                .len();
            let script = format!(
                "return fetch('{}', {{ headers: {{ Range: 'bytes=10-109' }} }}).then(async r => [r.status, r.headers.get('content-range'), (await r.arrayBuffer()).byteLength, crossOriginIsolated])",
                study_app::online::view::media_url(&clip)
            );
            let answer = browser.script(&script);
            assert_eq!(
                answer,
                json!([206, format!("bytes 10-109/{length}"), 100, true]),
                "{answer}"
            );
        }
        let db =
            study_app::online::db::Database::open(&dir.join("study.sqlite"), &protocol).unwrap();
        let token = db.tokens().unwrap()[0].clone();
        let rows = db.trials(&token).unwrap();
        let schedule = db.session(&token).unwrap().unwrap().schedule;
        assert_eq!(
            rows.len(),
            schedule.trials.len(),
            "{name}: every trial stored"
        );
        assert_eq!(seen, rows.len(), "{name}: every trial shown");
        let indices: Vec<usize> = rows.iter().map(|r| r.trial_index).collect();
        assert_eq!(
            indices,
            (0..rows.len()).collect::<Vec<_>>(),
            "{name}: each once, in order"
        );
        // The clips' rows carry the browser's frame log: the stand-ins' 8 frames, presented.
        for row in rows.iter().filter(|r| r.stim_file.ends_with(".mp4")) {
            assert_eq!(row.frames_expected, 8, "{name}: trial {}", row.trial_index);
            let presented = row.frames_presented.unwrap_or(0);
            assert!(
                (1..=8).contains(&presented),
                "{name}: trial {}: {presented} frames",
                row.trial_index
            );
        }
        // Side by side, the clips' onset difference is measured, as in the lab (a few ms).
        if name == "pairs" {
            let differences: Vec<f64> = rows
                .iter()
                .filter_map(|r| r.pair.as_ref().and_then(|p| p.onset_difference_ms))
                .collect();
            assert_eq!(
                differences.len(),
                rows.len(),
                "every pair's onset difference"
            );
            let worst = differences.iter().fold(0.0f64, |m, d| m.max(d.abs()));
            eprintln!("pairs: onset differences up to {worst:.1} ms");
            assert!(worst < 100.0, "{differences:?}");
        }
        // The tab switch on trial 4 is in that trial's page events.
        let logs = db.trial_logs(&token).unwrap();
        let switched = logs.iter().find(|l| l.index == 4).unwrap();
        assert!(
            switched.page_events.iter().any(|e| e.kind == "hidden"),
            "{name}: {:?}",
            switched.page_events
        );
        if name == "zh" {
            let frames: usize = logs
                .iter()
                .filter_map(|l| l.frames.as_ref())
                .map(|f| f.log.len())
                .sum();
            eprintln!(
                "zh: {frames} clip frames logged over {} clip trials",
                rows.len()
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    // A stimulus that does not load within the protocol's budget: its outcome (here "end",
    // after 1.5 s), the participant sent back with the server's code, not a page that hangs.
    let dir = common::temp("browser-slow");
    let text = std::fs::read_to_string(examples.join("zh-expression.toml")).unwrap();
    let text = text.replacen(
        "[timeline]\n",
        "[timeline]\npreload_budget_ms = 1500\nslow_preload = \"end\"\n",
        1,
    );
    std::fs::create_dir_all(dir.join("fonts")).unwrap();
    for font in std::fs::read_dir(examples.join("fonts")).unwrap() {
        let font = font.unwrap().path();
        std::fs::copy(&font, dir.join("fonts").join(font.file_name().unwrap())).unwrap();
    }
    std::fs::write(dir.join("protocol.toml"), text).unwrap();
    let protocol = protocols::load(&dir.join("protocol.toml")).unwrap();
    common::write_stimuli(&dir.join("stimuli"), &protocol, 2);
    let base = common::serve(
        protocol.clone(),
        &dir.join("stimuli"),
        &dir.join("study.sqlite"),
        "/api/study?cc={code}",
    );
    browser.open(&format!("{base}/?PROLIFIC_PID=slow"));
    browser.until(
        "return document.body.dataset.screen === 'consent'",
        "the consent",
    );
    // The session has started (its stimuli checked); now a clip goes missing.
    let missing = protocols::schedule(&protocol, protocol.randomization.seed, 0)
        .unwrap()
        .trials[0]
        .stim_file
        .clone();
    std::fs::remove_file(dir.join("stimuli").join(&missing)).unwrap();
    let started = Instant::now();
    while !browser.current_href().contains("cc=") {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "the page hung: {}",
            browser.script("return document.body.innerText")
        );
        if matches!(
            browser
                .script("return document.body.dataset.screen")
                .as_str(),
            Some("consent" | "instructions")
        ) {
            browser.click("main button", 0);
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(
        browser.current_href().contains("cc=N0TL0ADED"),
        "{}",
        browser.current_href()
    );
    let db = study_app::online::db::Database::open(&dir.join("study.sqlite"), &protocol).unwrap();
    let token = db.tokens().unwrap()[0].clone();
    assert_eq!(
        db.session(&token).unwrap().unwrap().state.as_str(),
        "preload_failed"
    );
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!("screenshots in {}", shots.display());
}
