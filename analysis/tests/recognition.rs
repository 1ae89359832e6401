//! The recognition statistics of `analysis report` against independent implementations:
//! another lab's four-emotion categorisation data (one row per trial, no `correct` column),
//! read through a column mapping, give per category the binomial test against chance,
//! Wagner's Hu and pc with the paired tests, the RM-ANOVA of arcsin(√Hu) − arcsin(√pc), κ and
//! χ², each equal to scipy / scikit-learn / statsmodels (`make_recognition_fixture.py`).
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

use std::path::{Path, PathBuf};

use analysis::report::{ReportOptions, run};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/recognition")
        .join(name)
}

/// Equal to 1e-9 relative (1e-15 absolute near zero).
fn close(ours: f64, theirs: &serde_json::Value, what: &str) {
    let theirs = theirs
        .as_f64()
        .unwrap_or_else(|| panic!("{what}: {theirs}"));
    assert!(
        (ours - theirs).abs() <= 1e-9 * theirs.abs() + 1e-15,
        "{what}: ours {ours}, theirs {theirs}"
    );
}

#[test]
fn recognition_statistics_equal_scipy_sklearn_and_statsmodels() {
    let protocol = protocols::load(&fixture("recognition.toml")).unwrap();
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("expected.json")).unwrap()).unwrap();
    let out = std::env::temp_dir().join(format!("mien-recognition-{}", std::process::id()));
    let mut options = ReportOptions::new(out.clone());
    options
        .mapping
        .columns
        .insert("participant_id".into(), "participant".into());
    let report = run(&protocol, &[fixture("answers.csv")], &options, &mut |_| {}).unwrap();
    let matrix = report.confusion.iter().find(|m| m.split.is_none()).unwrap();
    let r = matrix.recognition.as_ref().unwrap();
    for (ours, theirs) in r
        .categories
        .iter()
        .zip(expected["categories"].as_array().unwrap())
    {
        let what = |field: &str| format!("{} {field}", ours.category);
        assert_eq!(ours.category, theirs["category"].as_str().unwrap());
        assert_eq!(
            ours.against_chance.trials,
            theirs["trials"].as_u64().unwrap()
        );
        assert_eq!(
            ours.against_chance.correct,
            theirs["correct"].as_u64().unwrap()
        );
        close(
            ours.against_chance.p_binomial,
            &theirs["p_binomial"],
            &what("p_binomial"),
        );
        close(ours.mean_hu, &theirs["mean_hu"], &what("mean_hu"));
        close(ours.mean_pc, &theirs["mean_pc"], &what("mean_pc"));
        close(ours.t, &theirs["t"], &what("t"));
        close(ours.p, &theirs["p"], &what("p"));
        close(
            ours.p_bonferroni,
            &theirs["p_bonferroni"],
            &what("p_bonferroni"),
        );
        close(ours.p_holm, &theirs["p_holm"], &what("p_holm"));
    }
    let overall = &expected["overall"];
    assert_eq!(r.overall.trials, overall["trials"].as_u64().unwrap());
    assert_eq!(r.overall.correct, overall["correct"].as_u64().unwrap());
    close(
        r.overall.p_binomial,
        &overall["p_binomial"],
        "overall p_binomial",
    );
    close(r.kappa, &expected["kappa"], "kappa");
    let chi = &expected["chi_square"];
    close(r.chi_square.statistic, &chi["statistic"], "chi2");
    assert_eq!(r.chi_square.df as u64, chi["df"].as_u64().unwrap());
    close(r.chi_square.p, &chi["p"], "chi2 p");
    let anova = &r.anova.as_ref().unwrap()[0];
    assert_eq!(anova.effect, "emotion");
    close(anova.f, &expected["anova"]["F"], "F");
    close(anova.df1 as f64, &expected["anova"]["df1"], "df1");
    close(anova.df2 as f64, &expected["anova"]["df2"], "df2");
    close(anova.p, &expected["anova"]["p"], "ANOVA p");
    // Written beside the confusion matrix, and the participants' differences for R.
    let table = std::fs::read_to_string(out.join("tables/recognition_all_faces.csv")).unwrap();
    assert!(
        table.starts_with("category,trials,correct,accuracy,chance,p_binomial"),
        "{table}"
    );
    assert!(
        table.lines().last().unwrap().starts_with("overall,480,"),
        "{table}"
    );
    let differences = std::fs::read_to_string(out.join("data/recognition_all_faces.csv")).unwrap();
    assert_eq!(
        differences.lines().count(),
        13,
        "a header and 12 participants"
    );
    let markdown = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(markdown.contains("## Recognition"), "{markdown}");
    assert!(markdown.contains("Cohen's κ ="), "{markdown}");
    std::fs::remove_dir_all(&out).unwrap();
}

/// The same answers as a tab-separated and as a semicolon-separated file (the separator is
/// read from the header line) give the same report.
#[test]
fn tab_and_semicolon_separated_files_give_the_same_report() {
    let protocol = protocols::load(&fixture("recognition.toml")).unwrap();
    let csv = std::fs::read_to_string(fixture("answers.csv")).unwrap();
    assert!(!csv.contains('\t') && !csv.contains(';'));
    let dir = std::env::temp_dir().join(format!("mien-separators-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut reports = Vec::new();
    for (name, separator) in [
        ("answers.csv", ","),
        ("answers.tsv", "\t"),
        ("answers_excel.csv", ";"),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, csv.replace(',', separator)).unwrap();
        let mut options = ReportOptions::new(dir.join(format!("report-{name}")));
        options
            .mapping
            .columns
            .insert("participant_id".into(), "participant".into());
        let report = run(&protocol, &[path], &options, &mut |_| {}).unwrap();
        reports.push((report.confusion, report.analyses.len(), report.main_rows));
    }
    assert_eq!(reports[0].2, 480);
    assert_eq!(reports[0], reports[1], "tab-separated");
    assert_eq!(reports[0], reports[2], "semicolon-separated");
    std::fs::remove_dir_all(&dir).unwrap();
}
