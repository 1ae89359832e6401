//! The bad-input suite: malformed files of every kind a lab hands the tools — protocol files,
//! character and performance files, stimulus manifests, trial CSVs — each run through the
//! real binaries as a user runs them. Every case must end with a non-zero exit (not a panic),
//! a message naming the file (and, where the fault has one, its line), and no output written.
//!
//! The tools are the ones `cargo test --workspace` builds next to this test (target/debug).
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use protocols::MIENCAP_PROTOCOL_TOML;
use protocols::manifest::{MANIFEST_VERSION, Manifest, StimulusEntry};

/// A tool built beside this test binary (target/debug/deps/… → target/debug/<name>).
fn tool(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let path = exe
        .parent()
        .and_then(Path::parent)
        .unwrap()
        .join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(
        path.exists(),
        "{} is not built; run the workspace tests (`cargo test --workspace` builds every tool)",
        path.display()
    );
    path
}

/// 1-based line of the first occurrence of `marker` in `text`.
fn line_of(text: &str, marker: &str) -> usize {
    let offset = text
        .find(marker)
        .unwrap_or_else(|| panic!("marker {marker:?} not in the edited text"));
    text[..offset].matches('\n').count() + 1
}

fn crlf(text: &str) -> String {
    text.replace('\n', "\r\n")
}

fn bom(text: &str) -> Vec<u8> {
    [b"\xef\xbb\xbf".as_slice(), text.as_bytes()].concat()
}

/// Replaces the first `find` with bytes that are not UTF-8.
fn not_utf8(text: &str, find: &str) -> Vec<u8> {
    let at = text.find(find).unwrap();
    let mut bytes = text.as_bytes().to_vec();
    bytes[at] = 0xff;
    bytes
}

fn edit(text: &str, find: &str, replace: &str) -> String {
    assert!(text.contains(find), "{find:?} not in the text");
    text.replacen(find, replace, 1)
}

#[derive(Clone, Copy)]
enum Tool {
    /// `study-app --protocol p.toml check`
    ProtocolCheck,
    /// `stimuli-gen render --protocol p.toml …`
    RenderProtocol,
    /// `analysis report … --protocol p.toml`
    ReportProtocol,
    /// `stimuli-gen render --characters chars …` (rafe, blendshape only)
    RenderCharacters,
    /// `stimuli-gen render --performances perf …` (anger, milo, blendshape only)
    RenderPerformances,
    /// `study-app simulate --stimuli stim …`
    SimulateStimuli,
    /// `analysis report results …`
    Report,
    /// `analysis anova x.csv …`
    Anova,
}

struct Case {
    name: &'static str,
    tool: Tool,
    /// Files to write under the case folder (relative path → bytes), over the tool's base.
    files: Vec<(String, Vec<u8>)>,
    /// Files of the base to delete.
    remove: Vec<&'static str>,
    /// The file the message must name, relative to the case folder.
    names: String,
    /// The line the message must give after the file name, where the fault has one.
    line: Option<usize>,
    /// Further text the message must contain.
    says: Vec<&'static str>,
}

fn case(name: &'static str, tool: Tool, file: &'static str, bytes: impl Into<Vec<u8>>) -> Case {
    Case {
        name,
        tool,
        files: vec![(file.to_owned(), bytes.into())],
        remove: vec![],
        names: file.to_owned(),
        line: None,
        says: vec![],
    }
}

impl Case {
    fn at(mut self, line: usize) -> Self {
        self.line = Some(line);
        self
    }
    fn says(mut self, text: &'static str) -> Self {
        self.says.push(text);
        self
    }
    /// A further file of the case (beside the one it is named for).
    fn and_file(mut self, file: &str, bytes: impl Into<Vec<u8>>) -> Self {
        self.files.push((file.to_owned(), bytes.into()));
        self
    }
    fn names(mut self, file: impl Into<String>) -> Self {
        self.names = file.into();
        self
    }
    fn also(mut self, file: impl Into<String>, bytes: impl Into<Vec<u8>>) -> Self {
        self.files.push((file.into(), bytes.into()));
        self
    }
    fn without(mut self, file: &'static str) -> Self {
        self.remove.push(file);
        self
    }
}

/// The shared inputs every case starts from, made once.
struct Base {
    dir: PathBuf,
    /// A stimulus folder: every file of the reference schedules with a correct manifest.
    manifest: Manifest,
    /// Participant S01's trials CSV (image condition) from 24 simulated sessions.
    trials: String,
    /// A Mien-format performance of anger, and a Live Link Face take of it.
    performance: String,
    live_link: String,
}

fn base() -> Base {
    let dir = std::env::temp_dir().join(format!("mien-bad-input-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let protocol = protocols::miencap().unwrap();

    // Stimuli: stand-in bytes are enough, the manifest check hashes and does not decode.
    let stim = dir.join("base/stim");
    let mut entries = BTreeMap::new();
    for participant in 0..2 {
        for trial in protocols::schedule(&protocol, 1, participant)
            .unwrap()
            .trials
        {
            let bytes = format!("stand-in for {}", trial.stim_file).into_bytes();
            let path = stim.join(&trial.stim_file);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, &bytes).unwrap();
            entries.insert(
                trial.stim_file.clone(),
                StimulusEntry {
                    stimulus_id: trial.stimulus_id.clone(),
                    labels: trial.levels.clone(),
                    file: trial.stim_file.clone(),
                    sha256: protocols::hex_sha256(&bytes),
                    frames: 1,
                    fps: None,
                    duration_s: None,
                    apex_frame: None,
                    audio: None,
                },
            );
        }
    }
    let manifest = Manifest {
        format_version: MANIFEST_VERSION,
        study_id: protocol.study.id.clone(),
        protocol_sha256: protocol.sha256.clone(),
        generator: None,
        stimuli: entries.into_values().collect(),
    };

    // Trials: 24 simulated sessions through the real session code.
    let results = dir.join("base/results");
    study_app::simulate::simulate(&protocol, &results, 24, 1, std::time::Duration::ZERO, None)
        .unwrap();
    let trials =
        std::fs::read_to_string(results.join("miencap/sub-S01/sub-S01_ses-1_trials.csv")).unwrap();

    let perf = |extra: &[&str]| {
        let out = dir.join("perf.csv");
        let status = Command::new(tool("stimuli-gen"))
            .args(["performance", "--emotion", "anger", "--out"])
            .arg(&out)
            .args(extra)
            .status()
            .unwrap();
        assert!(status.success());
        std::fs::read_to_string(&out).unwrap()
    };
    Base {
        performance: perf(&[]),
        live_link: perf(&["--live-link"]),
        dir,
        manifest,
        trials,
    }
}

fn manifest_json(manifest: &Manifest) -> String {
    serde_json::to_string_pretty(manifest).unwrap()
}

fn cases(base: &Base) -> Vec<Case> {
    use Tool::*;
    let p = MIENCAP_PROTOCOL_TOML;
    let rafe = stimuli_gen::character::BUILT_IN
        .iter()
        .find(|(name, _)| *name == "rafe")
        .unwrap()
        .1;
    let perf = base.performance.as_str();
    let m = manifest_json(&base.manifest);
    let t = base.trials.as_str();
    // Row 3 of S01's file: its second trial, the first main one.
    let row3 = t.lines().nth(2).unwrap();
    // Row 3 with one field replaced (fields counted from 0 in protocols::record's order).
    let row3_with = |field: usize, value: &str| {
        let mut fields: Vec<&str> = row3.split(',').collect();
        fields[field] = value;
        edit(t, row3, &fields.join(","))
    };
    const TARGET_EMOTION: usize = 18;
    const RATING_INTENSITY: usize = 21;
    let rating_high = row3_with(RATING_INTENSITY, "high");
    let anova_csv = "p,c,y\n1,a,1.5\n1,b,2.5\n2,a,1.0\n2,b,3.0\n3,a,2.0\n3,b,2.75\n";

    let all = vec![
        // Protocol files.
        case("protocol: empty file", ProtocolCheck, "p.toml", ""),
        case(
            "protocol: syntax error",
            ProtocolCheck,
            "p.toml",
            edit(p, "expected_trials = 91", "expected_trials = 91 91"),
        )
        .at(line_of(p, "expected_trials = 91")),
        case(
            "protocol: unknown key",
            ProtocolCheck,
            "p.toml",
            edit(p, "levels = [\"neutral\"", "levles = [\"neutral\""),
        )
        .at(line_of(p, "levels = [\"neutral\""))
        .says("did you mean `levels`?"),
        case(
            "protocol: wrong type",
            ProtocolCheck,
            "p.toml",
            edit(p, "expected_trials = 91", "expected_trials = \"91\""),
        )
        .at(line_of(p, "expected_trials = 91")),
        case(
            "protocol: trial count disagrees",
            ProtocolCheck,
            "p.toml",
            edit(p, "expected_trials = 91", "expected_trials = 90"),
        )
        .at(line_of(p, "expected_trials = 91"))
        .says("yields 91 trials"),
        case(
            "protocol: not UTF-8",
            ProtocolCheck,
            "p.toml",
            not_utf8(p, "Faceware-style linear"),
        )
        .at(line_of(p, "Faceware-style linear"))
        .says("not UTF-8"),
        case(
            "protocol: BOM and CRLF, wrong type still located",
            ProtocolCheck,
            "p.toml",
            bom(&crlf(&edit(
                p,
                "expected_trials = 91",
                "expected_trials = \"91\"",
            ))),
        )
        .at(line_of(p, "expected_trials = 91")),
        case(
            "protocol: huge seed",
            ProtocolCheck,
            "p.toml",
            edit(p, "seed = 20240501", "seed = 99999999999999999999999999"),
        )
        .at(line_of(p, "seed = 20240501")),
        case(
            "protocol: duplicate key",
            ProtocolCheck,
            "p.toml",
            edit(
                p,
                "expected_trials = 91",
                "expected_trials = 91\nexpected_trials = 91",
            ),
        )
        .at(line_of(p, "expected_trials = 91") + 1),
        case(
            "protocol: stimulus path leaves the stimulus folder",
            ProtocolCheck,
            "p.toml",
            edit(
                p,
                "image = \"images/{stimulus_id}.png\"",
                "image = \"../../{stimulus_id}.png\"",
            ),
        )
        .at(line_of(p, "image = \"images/{stimulus_id}.png\"")),
        case(
            "protocol: two questions write one column",
            ProtocolCheck,
            "p.toml",
            edit(
                p,
                "column = \"rating_appeal\"",
                "column = \"rating_intensity\"",
            ),
        )
        .at(line_of(p, "column = \"rating_appeal\""))
        .says("would hold both"),
        case(
            "protocol: a key that is not a key",
            ProtocolCheck,
            "p.toml",
            edit(
                p,
                "correct_column = \"correct\"",
                "correct_column = \"correct\"\nkeys = { anger = \"ctrl+a\" }",
            ),
        )
        .at(line_of(p, "correct_column = \"correct\"") + 1)
        .says("unknown key `ctrl+a`"),
        case(
            "protocol: a slider without anchors",
            ProtocolCheck,
            "p.toml",
            edit(
                p,
                "kind = \"scale\"\nprompt = \"How attractive",
                "kind = \"slider\"\nprompt = \"How attractive",
            )
            .replace(
                "rt_column = \"rt_appeal_s\"\nmin = 1\nmax = 7\nmin_label = \"Not at all\"\nmax_label = \"Extremely\"\n",
                "rt_column = \"rt_appeal_s\"\nmin = 1\nmax = 7\n",
            ),
        )
        .at(line_of(p, "kind = \"scale\"\nprompt = \"How attractive"))
        .says("needs anchor labels"),
        case(
            "protocol: a planted effect on an undeclared level",
            ProtocolCheck,
            "p.toml",
            edit(
                p,
                "method = \"blendshape\" }, shift = -2.0",
                "method = \"blendshap\" }, shift = -2.0",
            ),
        )
        .at(line_of(p, "method = \"blendshape\" }, shift = -2.0"))
        .says("did you mean `blendshape`?"),
        case(
            "protocol: a format 2 key in a format 1 file",
            ProtocolCheck,
            "p.toml",
            edit(p, "format_version = 2", "format_version = 1"),
        )
        .at(line_of(p, "column = \"target_emotion\""))
        .says("needs format_version = 2"),
        case("protocol: missing file", ProtocolCheck, "p.toml", "").without("p.toml"),
        case(
            "protocol: a session of 4.55 billion trials (an allocation bomb)",
            ProtocolCheck,
            "p.toml",
            edit(
                p,
                "sets = [\"human\", \"characters\"]\n",
                "sets = [\"human\", \"characters\"]\nrepeat = 50000000\n",
            ),
        )
        .at(line_of(p, "sets = [\"human\", \"characters\"]\n") + 1)
        .says("4550000000 trials"),
        case(
            "protocol: a factor of 3,007 levels",
            ProtocolCheck,
            "p.toml",
            edit(
                p,
                "levels = [\"neutral\"",
                &format!(
                    "levels = [{}\"neutral\"",
                    (0..3000).map(|k| format!("\"l{k}\", ")).collect::<String>()
                ),
            ),
        )
        .at(line_of(p, "levels = [\"neutral\""))
        .says("has 3007 levels; a list of levels has at most 1000"),
        case(
            "protocol through stimuli-gen render",
            RenderProtocol,
            "p.toml",
            edit(p, "expected_trials = 91", "expected_trials = 90"),
        )
        .at(line_of(p, "expected_trials = 91")),
        case(
            "protocol through analysis report",
            ReportProtocol,
            "p.toml",
            edit(p, "levels = [\"neutral\"", "levles = [\"neutral\""),
        )
        .at(line_of(p, "levels = [\"neutral\"")),
        // Character files.
        case(
            "character: a glTF head claiming 10^9 vertices",
            RenderCharacters,
            "chars/rafe.toml",
            format!(
                "{rafe}\n[gltf]\nfile = \"vertex-bomb.gltf\"\nlandmark_vertices = [{}]\n",
                vec!["0"; 68].join(", ")
            ),
        )
        .and_file(
            "chars/vertex-bomb.gltf",
            std::fs::read(
                Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("../stimuli-gen/tests/data/vertex-bomb.gltf"),
            )
            .unwrap(),
        )
        .names("chars/vertex-bomb.gltf")
        .says("claims 1000000000 vertices")
        .says("max_vertices = N"),
        case(
            "character: wrong type",
            RenderCharacters,
            "chars/rafe.toml",
            edit(rafe, "jawOpen = 0.85", "jawOpen = \"wide\""),
        )
        .at(line_of(rafe, "jawOpen = 0.85")),
        case(
            "character: unknown blendshape",
            RenderCharacters,
            "chars/rafe.toml",
            edit(rafe, "jawOpen = 0.85", "jawOpne = 0.85"),
        )
        .at(line_of(rafe, "jawOpen = 0.85"))
        .says("jawOpen"),
        case(
            "character: value out of range",
            RenderCharacters,
            "chars/rafe.toml",
            edit(rafe, "width = 1.1\n", "width = -4.0\n"),
        )
        .at(line_of(rafe, "width = 1.1\n")),
        case(
            "character: syntax error",
            RenderCharacters,
            "chars/rafe.toml",
            edit(
                rafe,
                "skin = [0.95, 0.82, 0.74]",
                "skin = [0.95, 0.82, 0.74",
            ),
        )
        // The TOML parser meets the missing `]` at the start of the next line.
        .at(line_of(rafe, "skin = [0.95, 0.82, 0.74]") + 1),
        case(
            "character: unknown field",
            RenderCharacters,
            "chars/rafe.toml",
            edit(rafe, "jaw_width = 0.88", "jaw_widht = 0.88"),
        )
        .at(line_of(rafe, "jaw_width = 0.88")),
        case(
            "character: empty file",
            RenderCharacters,
            "chars/rafe.toml",
            "",
        ),
        case(
            "character: not UTF-8",
            RenderCharacters,
            "chars/rafe.toml",
            not_utf8(rafe, "broad square jaw"),
        )
        .at(line_of(rafe, "broad square jaw")),
        case(
            "character: BOM and CRLF, wrong type still located",
            RenderCharacters,
            "chars/rafe.toml",
            bom(&crlf(&edit(rafe, "jawOpen = 0.85", "jawOpen = \"wide\""))),
        )
        .at(line_of(rafe, "jawOpen = 0.85")),
        case(
            "character: huge value",
            RenderCharacters,
            "chars/rafe.toml",
            edit(rafe, "height = 1.26", "height = 1e300"),
        )
        .at(line_of(rafe, "height = 1.26")),
        // Performance files.
        case(
            "performance: unknown column",
            RenderPerformances,
            "perf/anger.csv",
            edit(perf, "jawOpen", "jawOpem"),
        )
        .at(1)
        .says("jawOpem"),
        case(
            "performance: not a number",
            RenderPerformances,
            "perf/anger.csv",
            {
                let row = perf.lines().nth(2).unwrap();
                let broken = row.replacen(',', ",oops", 2);
                edit(perf, row, &broken)
            },
        )
        .at(3)
        .says("is not a number"),
        case(
            "performance: a field missing",
            RenderPerformances,
            "perf/anger.csv",
            {
                let row = perf.lines().nth(3).unwrap();
                edit(perf, row, &row[..row.rfind(',').unwrap()])
            },
        )
        .at(4),
        case(
            "performance: empty file",
            RenderPerformances,
            "perf/anger.csv",
            "",
        ),
        case(
            "performance: corrupted Live Link take",
            RenderPerformances,
            "perf/anger.csv",
            base.live_link.replacen(",61,", ",61,oops", 1),
        )
        .at(2),
        case(
            "performance: huge value",
            RenderPerformances,
            "perf/anger.csv",
            {
                let row = perf.lines().nth(2).unwrap();
                let mut fields: Vec<&str> = row.split(',').collect();
                fields[5] = "1e999";
                edit(perf, row, &fields.join(","))
            },
        )
        .at(3),
        case(
            "performance: not UTF-8",
            RenderPerformances,
            "perf/anger.csv",
            {
                let row = perf.lines().nth(4).unwrap();
                not_utf8(perf, row)
            },
        )
        .at(5),
        case(
            "performance: CRLF, not a number still located",
            RenderPerformances,
            "perf/anger.csv",
            {
                let row = perf.lines().nth(2).unwrap();
                crlf(&edit(perf, row, &row.replacen(',', ",oops", 2)))
            },
        )
        .at(3),
        case(
            "performance: a column twice",
            RenderPerformances,
            "perf/anger.csv",
            edit(perf, "jawOpen", "jawForward"),
        )
        .at(1)
        .says("`jawForward` appears twice"),
        // Stimulus manifests.
        case(
            "manifest: missing",
            SimulateStimuli,
            "stim/manifest.json",
            "",
        )
        .without("stim/manifest.json")
        .says("stimuli-gen"),
        case(
            "manifest: truncated JSON",
            SimulateStimuli,
            "stim/manifest.json",
            &m[..m.len() / 2],
        ),
        case(
            "manifest: wrong type",
            SimulateStimuli,
            "stim/manifest.json",
            m.replacen("\"frames\": 1", "\"frames\": \"one\"", 1),
        )
        .at(line_of(&m, "\"frames\": 1")),
        case(
            "manifest: a stimulus not listed",
            SimulateStimuli,
            "stim/manifest.json",
            {
                let mut fewer = base.manifest.clone();
                fewer.stimuli.remove(3);
                manifest_json(&fewer)
            },
        )
        .says("not in the manifest"),
        case(
            "manifest: a stimulus changed after rendering",
            SimulateStimuli,
            "stim/manifest.json",
            m.clone(),
        )
        .also(format!("stim/{}", base.manifest.stimuli[5].file), "edited")
        .names(format!("stim/{}", base.manifest.stimuli[5].file))
        .says("differ from the SHA-256 in"),
        case(
            "manifest: a path out of the stimulus folder",
            SimulateStimuli,
            "stim/manifest.json",
            {
                let mut escaping = base.manifest.clone();
                escaping.stimuli[7].file = "../../outside.png".into();
                manifest_json(&escaping)
            },
        )
        .says("leaves the stimulus folder"),
        case(
            "manifest: empty file",
            SimulateStimuli,
            "stim/manifest.json",
            "",
        )
        .at(1),
        case(
            "manifest: not UTF-8",
            SimulateStimuli,
            "stim/manifest.json",
            not_utf8(&m, "study_id"),
        ),
        case(
            "manifest: not a SHA-256",
            SimulateStimuli,
            "stim/manifest.json",
            {
                let mut bad = base.manifest.clone();
                bad.stimuli[2].sha256 = "not-a-hash".into();
                manifest_json(&bad)
            },
        )
        .says("not a SHA-256"),
        case(
            "manifest: a file listed twice",
            SimulateStimuli,
            "stim/manifest.json",
            {
                let mut twice = base.manifest.clone();
                let copy = twice.stimuli[0].clone();
                twice.stimuli.push(copy);
                manifest_json(&twice)
            },
        )
        .says("repeats the file"),
        // Trial CSVs.
        case(
            "trials: a column missing",
            Report,
            "results/miencap/sub-S01/sub-S01_ses-1_trials.csv",
            edit(t, "rating_intensity,", ""),
        )
        .at(2),
        case(
            "trials: a required column absent",
            Report,
            "results/miencap/sub-S01/sub-S01_ses-1_trials.csv",
            t.replacen("target_emotion", "target", 1),
        )
        .at(1)
        .says("no column `target_emotion`"),
        case(
            "trials: wrong type",
            Report,
            "results/miencap/sub-S01/sub-S01_ses-1_trials.csv",
            rating_high.clone(),
        )
        .at(3)
        .says("expected a number"),
        case(
            "trials: a row twice",
            Report,
            "results/miencap/sub-S01/sub-S01_ses-1_trials.csv",
            format!("{t}{row3}\n"),
        )
        .at(t.lines().count() + 1)
        .says("repeats trial_index"),
        case(
            "trials: a session copied into a second file",
            Report,
            "results/miencap/sub-S02/copy_trials.csv",
            t,
        )
        .at(2)
        .says("repeats trial_index"),
        case(
            "trials: unbalanced cells (a trial missing)",
            Report,
            "results/miencap/sub-S01/sub-S01_ses-1_trials.csv",
            edit(t, &format!("{row3}\n"), ""),
        )
        .says("--allow-incomplete"),
        case(
            "trials: BOM and CRLF, wrong type still located",
            Report,
            "results/miencap/sub-S01/sub-S01_ses-1_trials.csv",
            bom(&crlf(&rating_high)),
        )
        .at(3),
        case(
            "trials: empty file",
            Report,
            "results/miencap/sub-S01/sub-S01_ses-1_trials.csv",
            "",
        )
        .at(1),
        case(
            "trials: huge rating",
            Report,
            "results/miencap/sub-S01/sub-S01_ses-1_trials.csv",
            row3_with(RATING_INTENSITY, "1e300"),
        )
        .at(3)
        .says("outside the protocol's scale"),
        case(
            "trials: not UTF-8",
            Report,
            "results/miencap/sub-S01/sub-S01_ses-1_trials.csv",
            not_utf8(t, row3),
        )
        .at(3),
        case(
            "trials: unknown level",
            Report,
            "results/miencap/sub-S01/sub-S01_ses-1_trials.csv",
            row3_with(TARGET_EMOTION, "angry"),
        )
        .at(3)
        .says("--recode"),
        case(
            "trials: torn last line",
            Report,
            "results/miencap/sub-S01/sub-S01_ses-1_trials.csv",
            &t[..t.len() - 40],
        )
        .at(t.lines().count())
        .says("incomplete"),
        case(
            "anova: the dependent variable is not a number",
            Anova,
            "x.csv",
            anova_csv.replacen("2.5", "2,5", 1),
        )
        .at(3),
        case(
            "anova: not UTF-8",
            Anova,
            "x.csv",
            not_utf8(anova_csv, "2,b,3.0"),
        )
        .at(5),
    ];
    let layout = protocols::RecordLayout::new(&protocols::miencap().unwrap());
    assert_eq!(
        layout.columns()[TARGET_EMOTION],
        "target_emotion",
        "the field indices follow the record's column order"
    );
    assert_eq!(layout.columns()[RATING_INTENSITY], "rating_intensity");
    all
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

#[test]
fn every_malformed_input_is_refused_with_its_place_and_no_output() {
    let base = base();
    let cases = cases(&base);
    assert!(cases.len() >= 40, "{} cases", cases.len());
    let mut failures = Vec::new();
    for (index, case) in cases.iter().enumerate() {
        let dir = base.dir.join(format!("case-{index:02}"));
        // Each tool's base inputs, then the case's files over them.
        match case.tool {
            Tool::SimulateStimuli => {
                copy_dir(&base.dir.join("base/stim"), &dir.join("stim"));
                std::fs::write(
                    dir.join("stim/manifest.json"),
                    manifest_json(&base.manifest),
                )
                .unwrap();
            }
            Tool::Report | Tool::ReportProtocol => {
                copy_dir(&base.dir.join("base/results"), &dir.join("results"));
            }
            _ => std::fs::create_dir_all(&dir).unwrap(),
        }
        for (file, bytes) in &case.files {
            let path = dir.join(file);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, bytes).unwrap();
        }
        for file in &case.remove {
            let _ = std::fs::remove_file(dir.join(file));
        }
        let d = |p: &str| dir.join(p);
        let small_render = [
            "--size",
            "32",
            "--duration",
            "0.2",
            "--only",
            "method=blendshape",
        ];
        let (mut command, output_dir) = match case.tool {
            Tool::ProtocolCheck => {
                let mut c = Command::new(tool("study-app"));
                c.arg("--protocol").arg(d("p.toml")).arg("check");
                (c, None)
            }
            Tool::RenderProtocol => {
                let mut c = Command::new(tool("stimuli-gen"));
                c.arg("render").arg("--protocol").arg(d("p.toml"));
                c.args(small_render).arg("--out").arg(d("out"));
                (c, Some(d("out")))
            }
            Tool::ReportProtocol => {
                let mut c = Command::new(tool("analysis"));
                c.arg("report").arg(d("results")).arg("--quiet");
                c.arg("--protocol")
                    .arg(d("p.toml"))
                    .arg("--out")
                    .arg(d("report"));
                (c, Some(d("report")))
            }
            Tool::RenderCharacters => {
                let mut c = Command::new(tool("stimuli-gen"));
                c.arg("render").args(small_render);
                c.args(["--only", "character=rafe", "--characters"])
                    .arg(d("chars"));
                c.arg("--out").arg(d("out"));
                (c, Some(d("out")))
            }
            Tool::RenderPerformances => {
                let mut c = Command::new(tool("stimuli-gen"));
                c.arg("render").args(small_render);
                c.args(["--only", "character=milo", "--only", "emotion=anger"]);
                c.arg("--performances").arg(d("perf"));
                c.arg("--out").arg(d("out"));
                (c, Some(d("out")))
            }
            Tool::SimulateStimuli => {
                let mut c = Command::new(tool("study-app"));
                c.args(["simulate", "--participants", "2", "--seed", "1"]);
                c.arg("--stimuli").arg(d("stim"));
                c.arg("--out").arg(d("sessions"));
                (c, Some(d("sessions")))
            }
            Tool::Report => {
                let mut c = Command::new(tool("analysis"));
                c.arg("report").arg(d("results")).arg("--quiet");
                c.arg("--out").arg(d("report"));
                (c, Some(d("report")))
            }
            Tool::Anova => {
                let mut c = Command::new(tool("analysis"));
                c.arg("anova").arg(d("x.csv"));
                c.args(["--subject", "p", "--within", "c", "--dv", "y"]);
                (c, None)
            }
        };
        let output = command.output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
        let mut problems = Vec::new();
        match output.status.code() {
            Some(1) => {}
            other => problems.push(format!("exit status {other:?}, expected 1")),
        }
        if stderr.contains("panicked") {
            problems.push("panicked".into());
        }
        let named = dir.join(&case.names).display().to_string();
        let expected = match case.line {
            Some(line) => format!("{named}:{line}"),
            None => named.clone(),
        };
        // A line number must be followed by `:` (a column) or `:` and a space.
        let located = stderr
            .match_indices(&expected)
            .any(|(at, _)| case.line.is_none() || stderr[at + expected.len()..].starts_with(':'));
        if !located {
            problems.push(format!("expected {expected} in the message"));
        }
        for text in &case.says {
            if !stderr.contains(text) {
                problems.push(format!("expected {text:?} in the message"));
            }
        }
        if !output.stdout.is_empty() && matches!(case.tool, Tool::Anova) {
            problems.push("printed a partial table".into());
        }
        if let Some(out) = output_dir {
            let written = mien_tests::files_under(&out);
            if !written.is_empty() {
                problems.push(format!("left output behind: {written:?}"));
            }
        }
        if !problems.is_empty() {
            failures.push(format!(
                "{}: {}\n--- stderr:\n{stderr}",
                case.name,
                problems.join("; ")
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n\n")
    );
    std::fs::remove_dir_all(&base.dir).unwrap();
}
