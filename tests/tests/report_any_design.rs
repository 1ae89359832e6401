//! `analysis report` on designs other than the reference: each example protocol, simulated
//! with its planted effects through the real session code, gives a report that finds them,
//! whose measures carry each question's own range (the figures' axes), and whose confusion
//! matrices equal a count made here with the csv crate. The example without a between factor
//! needs no flag.
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use analysis::report::{Analysis, Report, ReportOptions, run};
use protocols::model::QuestionKind;

fn example(name: &str) -> protocols::Protocol {
    protocols::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../protocols/examples/{name}.toml")),
    )
    .unwrap()
}

struct Study {
    protocol: protocols::Protocol,
    results: PathBuf,
    out: PathBuf,
    report: Report,
}

fn simulate_and_report(name: &str, participants: u32) -> Study {
    simulate_and_report_with(name, participants, false)
}

fn simulate_and_report_with(name: &str, participants: u32, no_exclusions: bool) -> Study {
    let protocol = example(name);
    let root = std::env::temp_dir().join(format!("mien-any-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let results = root.join("results");
    study_app::simulate::simulate(
        &protocol,
        &results,
        participants,
        protocol.randomization.seed,
        std::time::Duration::ZERO,
        None,
    )
    .unwrap();
    let out = root.join("report");
    let options = ReportOptions {
        no_exclusions,
        ..ReportOptions::new(out.clone())
    };
    let report = run(
        &protocol,
        std::slice::from_ref(&results),
        &options,
        &mut |_| {},
    )
    .unwrap_or_else(|e| panic!("{name}: {e}"));
    Study {
        protocol,
        results,
        out,
        report,
    }
}

fn analysis<'r>(report: &'r Report, measure: &str, group: &str, mixed: bool) -> &'r Analysis {
    report
        .analyses
        .iter()
        .find(|a| a.measure.name == measure && a.group == group && a.mixed == mixed)
        .unwrap_or_else(|| panic!("no {measure} analysis for {group} (mixed: {mixed})"))
}

fn p_of(a: &Analysis, effect: &str) -> f64 {
    let (i, e) = a
        .effects
        .iter()
        .enumerate()
        .find(|(_, e)| e.effect == effect)
        .unwrap_or_else(|| panic!("no effect {effect}"));
    analysis::report::apa::reported_p(e, a.corrections[i])
}

/// Every measure's range is its question's: 0–1 for accuracy, a scale's points, a slider's
/// ends — what the bar charts' axes span.
fn ranges_are_the_questions(study: &Study) {
    for a in &study.report.analyses {
        let q = study.protocol.question(&a.measure.name).unwrap();
        let expected = match &q.kind {
            QuestionKind::Choice { .. } => (0.0, 1.0),
            QuestionKind::Scale { min, max, .. } => (*min as f64, *max as f64),
            QuestionKind::Slider { min, max, .. } => (*min, *max),
        };
        assert_eq!(a.measure.range, expected, "{}", a.measure.name);
    }
}

/// Every confusion matrix equals a count of the trial files' (target, answer) pairs per
/// group and stimulus set, made here from the CSVs.
fn confusions_equal_an_independent_count(study: &Study) {
    let protocol = &study.protocol;
    let files: Vec<PathBuf> = mien_tests::files_under(&study.results)
        .into_iter()
        .filter(|p| p.to_string_lossy().ends_with("_trials.csv"))
        .collect();
    assert!(!files.is_empty());
    assert!(!study.report.confusion.is_empty());
    for m in &study.report.confusion {
        let q = protocol.question(&m.question).unwrap();
        let target = protocol.factor(&m.target_factor).unwrap();
        let group_column = protocol.between.as_ref().map(|b| b.column.clone());
        let mut counts: BTreeMap<(String, String), u64> = BTreeMap::new();
        for file in &files {
            let mut reader = csv::Reader::from_path(file).unwrap();
            let header = reader.headers().unwrap().clone();
            let col = |name: &str| header.iter().position(|h| h == name).unwrap();
            for record in reader.records() {
                let r = record.unwrap();
                if &r[col("is_practice")] == "true" || r[col("stimulus_set")] != *m.panel {
                    continue;
                }
                if let Some(g) = &group_column
                    && r[col(g)] != *m.group
                {
                    continue;
                }
                let answer = &r[col(&q.column)];
                if answer == "n/a" {
                    continue;
                }
                *counts
                    .entry((r[col(&target.column)].to_owned(), answer.to_owned()))
                    .or_default() += 1;
            }
        }
        for (i, row) in m.rows.iter().enumerate() {
            let total: u64 = m
                .columns
                .iter()
                .map(|c| counts.get(&(row.clone(), c.clone())).copied().unwrap_or(0))
                .sum();
            assert!(total > 0, "{} {row}: no trials", m.file_stem());
            for (j, column) in m.columns.iter().enumerate() {
                let n = counts
                    .get(&(row.clone(), column.clone()))
                    .copied()
                    .unwrap_or(0);
                assert_eq!(m.counts[i][j], n, "{} {row}->{column}", m.file_stem());
                let percent = 100.0 * n as f64 / total as f64;
                assert!((m.percent[i][j] - percent).abs() < 1e-9);
            }
        }
    }
}

fn figures_and_tables_written(study: &Study) {
    for a in study.report.analyses.iter().filter(|a| !a.mixed) {
        let png = study.out.join(format!("figures/bars_{}.png", a.stem));
        assert!(png.exists(), "{}", png.display());
        assert!(
            study
                .out
                .join(format!("tables/anova_{}.csv", a.stem))
                .exists()
        );
    }
    let md = std::fs::read_to_string(study.out.join("report.md")).unwrap();
    assert!(md.contains("## Analysis plan"));
    let html = std::fs::read_to_string(study.out.join("report.html")).unwrap();
    assert!(html.contains("<table>") && html.contains("<code>"));
    assert!(
        !html.contains('`'),
        "inline code is rendered, not shown as backticks"
    );
}

#[test]
fn a_study_without_a_between_factor_finds_its_planted_effects() {
    let study = simulate_and_report("style-uncanny", 12);
    let r = &study.report;
    assert_eq!(r.between, None);
    assert_eq!(r.participants, 12);
    // One within-participants ANOVA per measure over everyone, none per group, no mixed.
    assert_eq!(r.analyses.len(), 3);
    assert!(r.analyses.iter().all(|a| a.group == "all" && !a.mixed));
    for measure in ["technique", "naturalness", "eeriness"] {
        let a = analysis(r, measure, "all", false);
        assert_eq!(a.n, 12);
        let p = p_of(a, "style");
        assert!(p < 0.01, "{measure}: style p = {p}");
    }
    // The planted toon × keyframed drop in naturalness is an interaction.
    let naturalness = analysis(r, "naturalness", "all", false);
    assert!(p_of(naturalness, "style:animation") < 0.05);
    ranges_are_the_questions(&study);
    assert_eq!(
        analysis(r, "eeriness", "all", false).measure.range,
        (0.0, 100.0)
    );
    confusions_equal_an_independent_count(&study);
    figures_and_tables_written(&study);
}

#[test]
fn a_three_level_between_factor_gives_three_analyses_and_the_mixed_one() {
    let study = simulate_and_report("display-intensity", 12);
    let r = &study.report;
    assert_eq!(
        r.participants_by_group,
        BTreeMap::from([
            ("headset".to_owned(), 4),
            ("monitor".to_owned(), 4),
            ("phone".to_owned(), 4)
        ])
    );
    for group in ["monitor", "headset", "phone"] {
        let a = analysis(r, "intensity", group, false);
        assert_eq!(a.n, 4);
        assert!(p_of(a, "expression") < 0.001, "{group}");
    }
    let mixed = analysis(r, "intensity", "all", true);
    assert_eq!(mixed.n, 12);
    assert!(p_of(mixed, "expression") < 0.001);
    assert!(p_of(mixed, "speaker:expression") < 0.05);
    // The between factor is an effect of the mixed ANOVA; nothing was planted on it.
    assert!(mixed.effects.iter().any(|e| e.effect == "display"));
    assert_eq!(mixed.measure.range, (1.0, 9.0));
    ranges_are_the_questions(&study);
    // No scored choice: no confusion matrices, and the report says what it ran.
    assert!(r.confusion.is_empty());
    figures_and_tables_written_without_confusions(&study);
}

fn figures_and_tables_written_without_confusions(study: &Study) {
    for a in study.report.analyses.iter().filter(|a| !a.mixed) {
        assert!(
            study
                .out
                .join(format!("figures/bars_{}.png", a.stem))
                .exists()
        );
    }
    assert!(!study.out.join("figures/confusion.png").exists());
}

#[test]
fn a_chinese_study_with_a_timed_out_participant() {
    let study = simulate_and_report("zh-expression", 40);
    let r = &study.report;
    let recognised = analysis(r, "recognised", "all", false);
    // Participant 3's every window closed before an answer: excluded listwise, and listed.
    assert_eq!(recognised.n, 39);
    assert_eq!(recognised.excluded.len(), 1);
    assert!(p_of(recognised, "feeling") < 0.05);
    let intensity = analysis(r, "intensity", "all", false);
    assert!(p_of(intensity, "feeling") < 0.001);
    // The planted surprised → happy confusion.
    let m = &r.confusion[0];
    let surprised = m.rows.iter().position(|x| x == "surprised").unwrap();
    let happy = m.columns.iter().position(|x| x == "happy").unwrap();
    assert!(m.percent[surprised][happy] > 25.0, "{:?}", m.percent);
    ranges_are_the_questions(&study);
    confusions_equal_an_independent_count(&study);
    figures_and_tables_written(&study);
}

/// One simulated participant per rule breaks it: exactly those four are excluded, each with
/// its reason, in report.md and results.json; the ANOVA n drops by four; `--no-exclusions`
/// keeps them and still lists who the rules would exclude.
#[test]
fn declared_exclusions_leave_out_exactly_the_inattentive_participants() {
    let expected = [
        ("S02", "attention checks: 2 of 8 correct"),
        (
            "S04",
            "response times: 32 of 32 answered trials outside 0.2–10 s",
        ),
        ("S06", "answered 29 of 32 main trials"),
        ("S08", "straight-lining: `intensity` = "),
    ];
    let check_list = |report: &Report| {
        let excluded = &report.exclusions.participants;
        assert_eq!(
            excluded
                .iter()
                .map(|e| e.participant.as_str())
                .collect::<Vec<_>>(),
            expected.iter().map(|e| e.0).collect::<Vec<_>>()
        );
        for (e, (_, reason)) in excluded.iter().zip(expected) {
            assert_eq!(e.reasons.len(), 1, "{e:?}");
            assert!(e.reasons[0].starts_with(reason), "{e:?}");
        }
    };
    let applied = simulate_and_report_with("catch-trials", 16, false);
    assert!(applied.report.exclusions.applied);
    check_list(&applied.report);
    assert_eq!(applied.report.participants, 12);
    let kept = simulate_and_report_with("catch-trials", 16, true);
    assert!(!kept.report.exclusions.applied);
    check_list(&kept.report);
    assert_eq!(kept.report.participants, 16);
    for measure in ["emotion_choice", "intensity"] {
        let with = analysis(&applied.report, measure, "all", false);
        let without = analysis(&kept.report, measure, "all", false);
        assert_eq!((with.n, without.n), (12, 16), "{measure}");
        assert!(
            p_of(with, "emotion") < 0.001,
            "{measure}: the planted neutral effect"
        );
    }
    let md = std::fs::read_to_string(applied.out.join("report.md")).unwrap();
    for (participant, reason) in expected {
        assert!(
            md.lines()
                .any(|l| l.starts_with(&format!("| {participant} | {reason}"))),
            "{participant} in report.md"
        );
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(applied.out.join("results.json")).unwrap())
            .unwrap();
    assert_eq!(
        json["exclusions"]["participants"].as_array().unwrap().len(),
        4
    );
    let md = std::fs::read_to_string(kept.out.join("report.md")).unwrap();
    assert!(md.contains("Not applied (`--no-exclusions`)"));
    // The declared plan: Holm, and the nonparametric tests beside each ANOVA.
    for a in &applied.report.analyses {
        assert_eq!(a.adjust, protocols::analyses::Adjust::Holm);
        let np = a.nonparametric.as_ref().unwrap();
        assert_eq!(np.friedman.len(), 2, "emotion (4 levels) and face (3)");
        assert_eq!(np.signed_rank.len(), 6 + 3);
        assert_eq!(np.signed_rank.iter().filter(|s| s.n > 0).count(), 9);
    }
    let accuracy = analysis(&applied.report, "emotion_choice", "all", false);
    let friedman = &accuracy.nonparametric.as_ref().unwrap().friedman[0];
    assert_eq!(friedman.factor, "emotion");
    assert!(
        friedman.p < 0.01,
        "the planted neutral effect: {friedman:?}"
    );
    assert!(
        applied
            .out
            .join("tables/nonparametric_all_emotion_choice.csv")
            .exists()
    );
}

/// `[[confusions]]` with panels down by one factor and across by another: one figure per
/// between level; a set without the column factor (the human performances) is one panel.
#[test]
fn confusion_panels_by_any_two_factors() {
    let text = protocols::MIENCAP_PROTOCOL_TOML.replacen(
        "question = \"expression\"\nrows = \"method\"",
        "question = \"expression\"\nrows = \"character\"\ncolumns = \"method\"",
        1,
    );
    assert_ne!(text, protocols::MIENCAP_PROTOCOL_TOML);
    let protocol = protocols::parse_bytes(Path::new("grid.toml"), text.as_bytes()).unwrap();
    let root = std::env::temp_dir().join(format!("mien-grid-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let results = root.join("results");
    study_app::simulate::simulate(&protocol, &results, 4, 3, std::time::Duration::ZERO, None)
        .unwrap();
    let out = root.join("report");
    let options = ReportOptions::new(out.clone());
    let report = run(&protocol, &[results], &options, &mut |_| {}).unwrap();
    // Per media: the human panel once, and 4 characters × 3 methods.
    assert_eq!(report.confusion.len(), 2 * (1 + 4 * 3));
    for group in ["image", "video"] {
        let mine: Vec<_> = report
            .confusion
            .iter()
            .filter(|m| m.group == group)
            .collect();
        let human: Vec<_> = mine.iter().filter(|m| m.panel == "human").collect();
        assert_eq!(human.len(), 1);
        assert_eq!(human[0].column_level, None);
        for method in ["blendshape", "nrt", "rt"] {
            let cells: Vec<_> = mine
                .iter()
                .filter(|m| m.column_level.as_deref() == Some(method))
                .collect();
            assert_eq!(cells.len(), 4, "{group} {method}: one panel per character");
            // 2 participants per media × 7 emotions per character and method.
            for m in cells {
                let n: u64 = m.counts.iter().flatten().sum::<u64>() + m.unanswered;
                assert_eq!(n, 2 * 7, "{}", m.file_stem());
            }
        }
        assert!(out.join(format!("figures/confusion_{group}.png")).exists());
    }
    std::fs::remove_dir_all(&root).unwrap();
}
