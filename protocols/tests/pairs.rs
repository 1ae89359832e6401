//! Paired trials: the example of EMOTE's shape expands into its pairs, the schedule places
//! the members (random or counterbalanced), the record writes and reads them, simulated
//! preferences follow the planted Bradley–Terry worths, and malformed pairs are located.
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

use std::collections::BTreeMap;
use std::path::Path;

use protocols::record::{RecordLayout, ResponseValue};
use protocols::simulation::Participant;
use protocols::{Protocol, parse_bytes, schedule};
use statrs::distribution::{Binomial, DiscreteCDF};

const EXAMPLE: &str = include_str!("../examples/ab-preference.toml");

/// The example with planted preferences (log-odds worths, a bias toward place a, 10 % ties).
const PLANTED: &str = r#"
[simulation]
[[simulation.measures]]
question = "natural"
worth = { ours = 0.8, base1 = 0.0, base2 = -0.4, base3 = 0.3, truth = 1.2, broken = -2.0 }
position_bias = 0.25
tie_share = 0.1
"#;

fn load(text: &str) -> Protocol {
    parse_bytes(Path::new("ab-preference.toml"), text.as_bytes()).unwrap()
}

#[test]
fn the_example_expands_into_its_pairs_and_catch_trials() {
    let protocol = load(EXAMPLE);
    let trials = protocols::design::phase_trials(&protocol, &protocol.main);
    assert_eq!(trials.len(), 7 * 4 + 7 + 7);
    let by_set = |id: &'static str| trials.iter().filter(move |t| t.stimulus_set == id);
    for t in by_set("versus") {
        let pair = t.pair.as_ref().unwrap();
        assert_eq!(pair.factor.as_deref(), Some("method"));
        assert_eq!(
            pair.members[0].levels["method"], "ours",
            "each against ours"
        );
        assert_ne!(pair.members[1].levels["method"], "ours");
        assert_ne!(
            pair.members[1].levels["method"], "broken",
            "not a compared level"
        );
        assert_eq!(pair.members[0].levels["emotion"], t.levels["emotion"]);
        assert!(
            !t.levels.contains_key("method"),
            "the cell, without the compared factor"
        );
        assert_eq!(pair.better, None);
    }
    for t in by_set("same") {
        let pair = t.pair.as_ref().unwrap();
        assert_eq!(
            pair.members[0], pair.members[1],
            "a stimulus against itself"
        );
        assert_eq!(pair.factor, None);
    }
    for t in by_set("known_bad") {
        let pair = t.pair.as_ref().unwrap();
        let better = pair.better.unwrap();
        assert_eq!(pair.members[better].levels["method"], "truth");
        assert_eq!(pair.members[1 - better].levels["method"], "broken");
    }
    // The member files follow the set's template.
    let first = &trials[0];
    assert_eq!(
        first.member_file(&protocol, "default", 1).unwrap(),
        format!("clips/base1_{}.mp4", first.levels["emotion"])
    );
}

#[test]
fn random_positions_flip_half_the_pairs_and_counterbalanced_ones_alternate() {
    let protocol = load(EXAMPLE);
    let (mut flipped, mut pairs) = (0u64, 0u64);
    for participant in 0..200 {
        let s = schedule(&protocol, 3, participant).unwrap();
        for t in &s.trials {
            let pair = t.pair.as_ref().unwrap();
            pairs += 1;
            flipped += u64::from(pair.flipped);
            // The better member's place is where the truth went.
            if let Some(place) = &pair.better {
                let member = if place == "a" { &pair.a } else { &pair.b };
                assert_eq!(member.level, "truth");
            }
            assert_eq!(t.stim_file, "n/a");
            assert_eq!(t.files().len(), 2);
        }
    }
    let within = |k: u64, n: u64, p: f64| {
        let b = Binomial::new(p, n).unwrap();
        b.cdf(k) > 0.005 && b.sf(k.saturating_sub(1)) > 0.005
    };
    assert!(within(flipped, pairs, 0.5), "{flipped} of {pairs} flipped");
    // Counterbalanced: two consecutive participants see every pair in opposite orders.
    let text = EXAMPLE.replace(
        "against = \"ours\" }",
        "against = \"ours\", positions = \"counterbalanced\" }",
    );
    let protocol = load(&text);
    let order = |participant| {
        let mut s = schedule(&protocol, 3, participant).unwrap();
        s.trials.retain(|t| t.stimulus_set == "versus");
        s.trials.sort_by(|x, y| x.stimulus_id.cmp(&y.stimulus_id));
        s.trials
            .iter()
            .map(|t| t.pair.as_ref().unwrap().flipped)
            .collect::<Vec<_>>()
    };
    let (first, second) = (order(0), order(1));
    assert_eq!(first.len(), 28);
    assert!(first.iter().zip(&second).all(|(a, b)| a != b));
    assert_eq!(
        first.iter().filter(|f| **f).count(),
        14,
        "half of one participant's pairs"
    );
}

#[test]
fn a_paired_row_is_written_and_read_back_with_its_members_and_chosen_level() {
    let protocol = load(&format!("{EXAMPLE}{PLANTED}"));
    let layout = RecordLayout::new(&protocol);
    let columns = layout.columns();
    for name in protocols::columns::PAIR {
        assert!(columns.iter().any(|c| c == name), "{name}");
    }
    assert!(columns.iter().any(|c| c == "natural_level"));
    let s = schedule(&protocol, 3, 0).unwrap();
    let trial = &s.trials[0];
    let pair = trial.pair.as_ref().unwrap();
    let mut participant = Participant::new(&protocol, 3, 0, None);
    let answers = participant.trial(trial).answers;
    let (value, rt) = answers[0].clone().unwrap();
    let record = protocols::record::TrialRecord {
        study_id: protocol.study.id.clone(),
        app_version: "test".into(),
        protocol_sha256: protocol.sha256.clone(),
        participant_id: "P01".into(),
        session_id: "1".into(),
        condition: None,
        seed: 3,
        is_practice: false,
        trial_index: 0,
        trial_number: 1,
        stimulus_set: trial.stimulus_set.clone(),
        stimulus_kind: trial.kind.clone(),
        stimulus_id: trial.stimulus_id.clone(),
        stim_file: trial.stim_file.clone(),
        stim_sha256: "n/a".into(),
        levels: trial.levels.clone(),
        responses: vec![Some(protocols::record::Response {
            value: value.clone(),
            rt_s: rt,
        })],
        stim_onset_s: Some(1.0),
        frames_expected: 12,
        frames_presented: Some(12),
        trial_start_utc: "2026-01-01T00:00:00Z".into(),
        status: protocols::record::TrialStatus::Completed,
        pair: Some(protocols::record::PairRecord {
            layout: "side_by_side".into(),
            a: protocols::record::MemberRecord {
                stimulus_id: pair.a.stimulus_id.clone(),
                stim_file: pair.a.stim_file.clone(),
                stim_sha256: "aa".into(),
                level: pair.a.level.clone(),
            },
            b: protocols::record::MemberRecord {
                stimulus_id: pair.b.stimulus_id.clone(),
                stim_file: pair.b.stim_file.clone(),
                stim_sha256: "bb".into(),
                level: pair.b.level.clone(),
            },
            onset_difference_ms: Some(0.4),
        }),
    };
    let fields = layout.named_fields(&record);
    let chosen = match &value {
        ResponseValue::Option(place) if place == "a" => pair.a.level.clone(),
        ResponseValue::Option(place) if place == "b" => pair.b.level.clone(),
        _ => "tie".to_owned(),
    };
    assert_eq!(fields["natural_level"], chosen);
    assert_eq!(fields["a_level"], pair.a.level);
    assert_eq!(fields["b_stim_sha256"], "bb");
    assert_eq!(fields["pair_onset_difference_ms"], "0.4");
    let line = layout.to_csv_line(&record).unwrap();
    let row = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(line.as_bytes())
        .records()
        .next()
        .unwrap()
        .unwrap();
    assert_eq!(layout.parse(&row).unwrap(), record);
    // The sidecar describes every column.
    let sidecar = protocols::record::sidecar(&protocol);
    for name in columns {
        assert!(sidecar[name]["Description"].is_string(), "{name}");
    }
}

/// 2,000 simulated participants of the example: for every ordered pair of levels (a, b), the
/// share of `a` among the answers that are not ties is within the exact 99 % binomial
/// interval of the planted Bradley–Terry probability with the position bias,
/// 1 / (1 + exp(−(worth_a − worth_b + bias))), and the share of ties within that of
/// Davidson's P(tie) (10 % between members of equal worth). (22 checks at 99 % each, on one
/// fixed seed: deterministic.)
#[test]
fn simulated_preferences_follow_the_planted_bradley_terry_worths() {
    let protocol = load(&format!("{EXAMPLE}{PLANTED}"));
    let model = protocol.simulation.measures[0].preference.clone().unwrap();
    // Per ordered pair of levels: (a chosen, not ties, ties, answers).
    let mut counts: BTreeMap<(String, String), (u64, u64, u64, u64)> = BTreeMap::new();
    for participant in 0..2000 {
        let s = schedule(&protocol, 6, participant).unwrap();
        let mut simulated = Participant::new(&protocol, 6, participant, None);
        for trial in &s.trials {
            let pair = trial.pair.as_ref().unwrap();
            let Some((ResponseValue::Option(place), _)) = simulated.trial(trial).answers[0].clone()
            else {
                panic!("a preference is answered with a place");
            };
            let key = (pair.a.level.clone(), pair.b.level.clone());
            let entry = counts.entry(key).or_default();
            entry.3 += 1;
            if place == "tie" {
                entry.2 += 1;
                continue;
            }
            entry.0 += u64::from(place == "a");
            entry.1 += 1;
        }
    }
    let within_99 = |k: u64, n: u64, p: f64| {
        let b = Binomial::new(p, n).unwrap();
        b.cdf(k) > 0.005 && b.sf(k.saturating_sub(1)) > 0.005
    };
    // (ours, x) and (x, ours) for 4 x, the truth/broken pair both ways, n/a against itself.
    assert_eq!(counts.len(), 4 * 2 + 2 + 1);
    for ((a, b), (chose_a, n, ties, answers)) in &counts {
        let (p, p_tie) = (model.p_a(a, b), model.p_tie(a, b));
        println!(
            "{a} vs {b}: a {chose_a}/{n} = {:.3} (planted {p:.3}); ties {ties}/{answers} = {:.3} (planted {p_tie:.3})",
            *chose_a as f64 / *n as f64,
            *ties as f64 / *answers as f64
        );
        assert!(
            within_99(*chose_a, *n, p),
            "{a} vs {b}: {chose_a} of {n}, planted {p}"
        );
        assert!(
            within_99(*ties, *answers, p_tie),
            "{a} vs {b}: {ties} ties of {answers}, planted {p_tie}"
        );
    }
    // A stimulus against itself: the planted tie share, a little less with the position bias.
    let same = model.p_tie("n/a", "n/a");
    assert!(same < 0.1 && same > 0.099, "{same}");
}

#[test]
fn malformed_pairs_are_located_and_explained() {
    let cases: &[(&str, &str, &str, &str)] = &[
        (
            "compare = \"method\", levels = [\"truth\", \"broken\"]",
            "compare = \"methd\", levels = [\"truth\", \"broken\"]",
            "\"methd\"",
            "names factor `methd`, which is not declared",
        ),
        (
            "levels = [\"truth\", \"broken\"], better = \"truth\"",
            "levels = [\"truth\", \"broken\"], better = \"ours\"",
            "\"ours\" }\n[main]",
            "`better` is `ours`, which is not a compared level of `method`",
        ),
        (
            "pairs = { identical = true }",
            "pairs = { identical = true, against = \"ours\" }",
            "\"ours\" }\n[[stimulus_sets]]\nid = \"known_bad\"",
            "identical pairs compare nothing, so `against` does not apply",
        ),
        (
            "cross = [\"emotion\"]\nstimulus_id = \"ours_{emotion}\"\nfiles = { default = \"clips/{stimulus_id}.mp4\" }\npairs = { identical = true }",
            "cross = [\"emotion\"]\nstimulus_id = \"ours_{emotion}\"\nfiles = { default = \"clips/{stimulus_id}.mp4\" }",
            "\"same\"",
            "stimulus set `same` shows one stimulus, but the protocol's other sets present pairs",
        ),
        (
            "kind = \"preference\"",
            "kind = \"preferense\"",
            "\"preferense\"",
            "did you mean `preference`?",
        ),
        (
            "against = \"ours\" }",
            "against = \"ours\", layout = \"stacked\" }",
            "\"stacked\"",
            "unknown pair layout `stacked`",
        ),
    ];
    for (find, replace, at, says) in cases {
        assert!(EXAMPLE.contains(find), "{find}");
        let text = EXAMPLE.replacen(find, replace, 1);
        let error = parse_bytes(Path::new("p.toml"), text.as_bytes()).unwrap_err();
        let message = error.to_string();
        let offset = text.find(at).unwrap();
        let line = text[..offset].lines().count().max(1);
        let line = if text[..offset].ends_with('\n') {
            line + 1
        } else {
            line
        };
        let column = offset - text[..offset].rfind('\n').map_or(0, |i| i + 1) + 1;
        assert!(
            message.contains(&format!("p.toml:{line}:{column}:")),
            "{find}: expected {line}:{column} in\n{message}"
        );
        assert!(
            message.contains(says),
            "{find}: expected {says:?} in\n{message}"
        );
    }
}

#[test]
fn the_attention_check_takes_only_catch_pairs_whose_answer_is_known() {
    let with = |sets: &str, tie: bool| {
        let text = format!(
            "{}\n[exclusions]\nattention = {{ sets = {sets}, min_accuracy = 0.75 }}\n",
            if tie {
                EXAMPLE.to_owned()
            } else {
                EXAMPLE.replace("tie = true\n", "")
            }
        );
        parse_bytes(Path::new("p.toml"), text.as_bytes())
    };
    let ok = with("[\"same\", \"known_bad\"]", true).unwrap();
    let rule = ok.report.exclusions.attention.as_ref().unwrap();
    assert_eq!(rule.question, "natural");
    let message = with("[\"versus\"]", true).unwrap_err().to_string();
    assert!(
        message.contains("check set `versus` compares levels with no known-better one"),
        "{message}"
    );
    let message = with("[\"same\"]", false).unwrap_err().to_string();
    assert!(message.contains("offers no \"no preference\""), "{message}");
}
