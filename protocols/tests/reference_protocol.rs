//! The reference protocol (MienCap) and the schedules it yields.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use std::collections::BTreeMap;
use std::path::Path;

use protocols::model::StimulusKind;
use protocols::schedule::violates_constraints;
use protocols::{Protocol, miencap, parse_bytes, schedule};

fn reference() -> Protocol {
    miencap().expect("the reference protocol loads")
}

fn reference_with(extra_randomization: &str) -> Protocol {
    let text = protocols::MIENCAP_PROTOCOL_TOML.replace(
        "order = \"shuffle\"",
        &format!("order = \"shuffle\"\n{extra_randomization}"),
    );
    parse_bytes(Path::new("variant.toml"), text.as_bytes()).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn the_file_on_disk_is_the_built_in_copy() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("miencap/protocol.toml");
    let from_disk = protocols::load(&path).unwrap();
    assert_eq!(from_disk.sha256, reference().sha256);
}

#[test]
fn reference_yields_one_practice_and_91_main_trials_each_cell_once() {
    let protocol = reference();
    let s = schedule(&protocol, protocol.randomization.seed, 0).unwrap();
    assert_eq!(s.trials.len(), 92);
    assert!(s.trials[0].is_practice, "practice comes first");
    assert_eq!(s.trials.iter().filter(|t| t.is_practice).count(), 1);
    let main: Vec<_> = s.trials.iter().filter(|t| !t.is_practice).collect();
    assert_eq!(main.len(), 91);
    assert_eq!(
        main.iter().map(|t| t.trial_number).collect::<Vec<_>>(),
        (1..=91).collect::<Vec<_>>()
    );

    // Every character × emotion × method cell exactly once, every human emotion exactly once.
    let mut cells: BTreeMap<(String, String, String), usize> = BTreeMap::new();
    let mut human: BTreeMap<String, usize> = BTreeMap::new();
    for t in &main {
        if t.kind == StimulusKind::Human.as_str() {
            *human.entry(t.levels["emotion"].clone()).or_default() += 1;
        } else {
            *cells
                .entry((
                    t.levels["character"].clone(),
                    t.levels["emotion"].clone(),
                    t.levels["method"].clone(),
                ))
                .or_default() += 1;
        }
    }
    let factor = |name: &str| {
        protocol
            .factor(name)
            .unwrap()
            .level_names()
            .map(str::to_owned)
            .collect::<Vec<_>>()
    };
    assert_eq!(human.len(), 7);
    assert!(human.values().all(|&n| n == 1));
    for c in factor("character") {
        for e in factor("emotion") {
            for m in factor("method") {
                assert_eq!(
                    cells.get(&(c.clone(), e.clone(), m.clone())),
                    Some(&1),
                    "{c} {e} {m}"
                );
            }
        }
    }
    assert_eq!(cells.len(), 84);
    // 21 primary trials and 63 secondary.
    let character = protocol.character_factor().unwrap();
    let primary = main
        .iter()
        .filter(|t| {
            t.levels.get("character").and_then(|c| character.role_of(c))
                == Some(protocols::model::CharacterRole::Primary)
        })
        .count();
    assert_eq!(primary, 21);
}

#[test]
fn stimulus_files_follow_the_condition() {
    let protocol = reference();
    for participant in 0..4 {
        let s = schedule(&protocol, 3, participant).unwrap();
        let extension = if s.condition == "image" {
            ".png"
        } else {
            ".mp4"
        };
        for t in &s.trials {
            assert!(
                t.stim_file.ends_with(extension),
                "{} in condition {}",
                t.stim_file,
                s.condition
            );
            assert!(t.stim_file.contains(&t.stimulus_id));
        }
    }
}

#[test]
fn twenty_four_participants_split_12_12_and_every_pair_is_balanced() {
    let protocol = reference();
    for seed in [protocol.randomization.seed, 0, 1, 99] {
        let conditions: Vec<String> = (0..24)
            .map(|i| protocols::assign_condition(&protocol, seed, i).0)
            .collect();
        assert_eq!(conditions.iter().filter(|c| *c == "image").count(), 12);
        assert_eq!(conditions.iter().filter(|c| *c == "video").count(), 12);
        for k in 1..=12 {
            let prefix = &conditions[..2 * k];
            assert_eq!(
                prefix.iter().filter(|c| *c == "image").count(),
                k,
                "seed {seed}, first {} participants",
                2 * k
            );
        }
    }
}

#[test]
fn blocks_are_not_all_in_the_same_order() {
    let protocol = reference();
    let firsts: Vec<String> = (0..24)
        .step_by(2)
        .map(|i| protocols::assign_condition(&protocol, 5, i).0)
        .collect();
    assert!(
        firsts.iter().any(|c| c == "image") && firsts.iter().any(|c| c == "video"),
        "{firsts:?}"
    );
}

#[test]
fn participants_get_different_orders_and_the_same_seed_the_same_order() {
    let protocol = reference();
    let a = schedule(&protocol, 11, 0).unwrap();
    let b = schedule(&protocol, 11, 1).unwrap();
    let ids = |s: &protocols::Schedule| {
        s.trials
            .iter()
            .map(|t| t.stimulus_id.clone())
            .collect::<Vec<_>>()
    };
    assert_ne!(ids(&a), ids(&b));
    assert_eq!(a, schedule(&protocol, 11, 0).unwrap());
    assert_ne!(ids(&a), ids(&schedule(&protocol, 12, 0).unwrap()));
}

/// The schedule of participant 1 under the reference seed, pinned. If this fails, the order a
/// study already running would give its next participant has changed: that is a breaking
/// change needing a new `rng::ALGORITHM_VERSION`, not a golden-file update.
#[test]
fn golden_schedule_is_pinned() {
    let protocol = reference();
    let s = schedule(&protocol, 20240501, 0).unwrap();
    let actual: String = s
        .trials
        .iter()
        .map(|t| format!("{} {} {}\n", t.trial_index, t.stimulus_id, t.stim_file))
        .collect();
    let actual = format!("condition {}\n{actual}", s.condition);
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden/miencap_seed20240501_participant1.txt");
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &actual).unwrap();
    }
    let expected = std::fs::read_to_string(&path).expect(
        "golden file exists (create with UPDATE_GOLDEN=1 only for a new algorithm version)",
    );
    assert_eq!(actual, expected);
}

fn check_constraint_over_1000(extra: &str) {
    let protocol = reference_with(extra);
    assert!(!protocol.randomization.max_run.is_empty());
    for participant in 0..1000 {
        let s = schedule(&protocol, 42, participant).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.trials.iter().filter(|t| !t.is_practice).count(), 91);
        if let Some(violation) = violates_constraints(&s, &protocol.randomization.max_run) {
            panic!("participant {participant}: {violation}");
        }
    }
}

#[test]
fn no_two_consecutive_trials_share_a_character_over_1000_schedules() {
    check_constraint_over_1000("no_repeat = [\"character\"]");
}

#[test]
fn no_two_consecutive_trials_share_a_stimulus_or_emotion_over_1000_schedules() {
    check_constraint_over_1000("no_repeat = [\"stimulus_id\", \"emotion\"]");
}

#[test]
fn maximum_run_lengths_hold_over_1000_schedules() {
    check_constraint_over_1000("max_run = { method = 2, emotion = 2, character = 2 }");
}

#[test]
fn unconstrained_orders_do_happen_to_repeat_characters() {
    // Otherwise the constraint tests above would prove nothing.
    let protocol = reference();
    let max_run = BTreeMap::from([("character".to_owned(), 1)]);
    let violating = (0..50)
        .filter(|&p| violates_constraints(&schedule(&protocol, 42, p).unwrap(), &max_run).is_some())
        .count();
    assert!(violating > 40, "{violating}");
}

#[test]
fn impossible_constraints_are_reported_not_looped_on() {
    // 84 of 91 trials are character trials: they cannot avoid following one another.
    let protocol = reference_with("no_repeat = [\"stimulus_set\"]\nmax_attempts = 5000");
    let error = schedule(&protocol, 1, 0).unwrap_err();
    assert!(
        matches!(error, protocols::ScheduleError::Impossible { .. }),
        "{error}"
    );
    assert!(error.to_string().contains("relax `no_repeat`"), "{error}");
}
