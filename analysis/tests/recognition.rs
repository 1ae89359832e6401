//! The recognition statistics of `analysis report` against independent implementations:
//! another lab's four-emotion categorisation data (one row per trial, no `correct` column),
//! read through a column mapping, give per category the binomial test against chance,
//! Wagner's Hu and pc with the paired tests, the RM-ANOVA of arcsin(√Hu) − arcsin(√pc), κ and
//! χ², each equal to scipy / scikit-learn / statsmodels (`make_recognition_fixture.py`).
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

use std::path::{Path, PathBuf};

use analysis::input::ReadOptions;
use analysis::report::from_data::DataDesign;
use analysis::report::trials::Mapping;
use analysis::report::{ReportOptions, run};
use protocols::pattern::PathPattern;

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
    let expected = expected();
    let out = std::env::temp_dir().join(format!("mien-recognition-{}", std::process::id()));
    let mut options = ReportOptions::new(out.clone());
    options
        .mapping
        .columns
        .insert("participant_id".into(), "participant".into());
    let report = run(&protocol, &[fixture("answers.csv")], &options, &mut |_| {}).unwrap();
    check_recognition(&report, &expected);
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

fn expected() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(fixture("expected.json")).unwrap()).unwrap()
}

/// Every recognition statistic of the report's unsplit matrix equals the fixture's.
fn check_recognition(report: &analysis::report::Report, expected: &serde_json::Value) {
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
}

/// What the command line of the README's "Reanalysing another lab's data" says, as the
/// library takes it: no protocol, the design from `--within`/`--choice`/`--target`/`--slider`,
/// the other lab's labels recoded, the participant from the path (TSV folder) or a column.
fn other_lab(path_pattern: Option<&str>, decimal_comma: bool) -> (DataDesign, Mapping) {
    let design = DataDesign {
        within: vec!["emotion".into()],
        choices: vec!["response".into()],
        target: Some("emotion".into()),
        options: ["anger", "fear", "happiness", "sadness", "other"]
            .map(String::from)
            .to_vec(),
        sliders: vec![("confidence".into(), 0.0, 100.0)],
        ..DataDesign::default()
    };
    let levels = [
        ("ANG", "anger"),
        ("FEA", "fear"),
        ("HAP", "happiness"),
        ("SAD", "sadness"),
        ("Angry", "anger"),
        ("Afraid", "fear"),
        ("Happy", "happiness"),
        ("Sad", "sadness"),
        ("None of these", "other"),
    ];
    let mapping = Mapping {
        columns: [("participant_id".to_owned(), "participant".to_owned())].into(),
        levels: levels
            .iter()
            .map(|(a, b)| ((*a).to_owned(), (*b).to_owned()))
            .collect(),
        filters: vec![],
        input: ReadOptions {
            decimal_comma,
            path_pattern: path_pattern.map(|p| PathPattern::parse(p).unwrap()),
            ..ReadOptions::default()
        },
    };
    (design, mapping)
}

/// The report of `inputs` without a protocol, and the protocol text it ran from.
fn report_from_data(
    inputs: &[PathBuf],
    design: &DataDesign,
    mapping: Mapping,
    out: &Path,
) -> (analysis::report::Report, String) {
    let files = analysis::input::find_files(inputs, &mapping.input).unwrap();
    let text = analysis::report::from_data::protocol_text(&files, &mapping, design).unwrap();
    let protocol = protocols::parse_bytes(Path::new("protocol.toml"), text.as_bytes())
        .unwrap_or_else(|e| panic!("{e}\n{text}"));
    let mut options = ReportOptions::new(out.to_path_buf());
    options.mapping = mapping;
    (run(&protocol, inputs, &options, &mut |_| {}).unwrap(), text)
}

/// The confidence slider's RM-ANOVA by emotion equals statsmodels' AnovaRM (decimal numbers
/// read as the file writes them).
fn check_confidence(report: &analysis::report::Report, expected: &serde_json::Value) {
    let analysis = report
        .analyses
        .iter()
        .find(|a| a.measure.name == "confidence")
        .unwrap();
    assert_eq!(analysis.n, 12);
    let effect = &analysis.effects[0];
    assert_eq!(effect.effect, "emotion");
    let theirs = &expected["confidence_anova"];
    close(effect.f, &theirs["F"], "confidence F");
    close(effect.df1 as f64, &theirs["df1"], "confidence df1");
    close(effect.df2 as f64, &theirs["df2"], "confidence df2");
    close(effect.p, &theirs["p"], "confidence p");
}

/// Another lab's folder of per-participant TSV files (the participant only in the folder
/// name, its own labels, no `correct` column), the same rows as one .xlsx sheet and as a
/// semicolon-separated file with decimal commas: each, without a protocol, gives the
/// fixture's recognition statistics and confidence ANOVA.
#[test]
fn another_labs_folder_workbook_and_decimal_comma_file_equal_the_fixture() {
    let expected = expected();
    let root = std::env::temp_dir().join(format!("mien-other-lab-{}", std::process::id()));
    let (design, mapping) = other_lab(Some("participant-{participant}/faces_task.tsv"), false);
    let (folder, text) =
        report_from_data(&[fixture("other-lab")], &design, mapping, &root.join("tsv"));
    assert!(
        text.contains("options = [\"anger\", \"fear\", \"happiness\", \"sadness\", \"other\"]"),
        "{text}"
    );
    assert_eq!(folder.participants, 12);
    assert_eq!(folder.files.len(), 12);
    check_recognition(&folder, &expected);
    check_confidence(&folder, &expected);

    let (design, mapping) = other_lab(None, false);
    let (workbook, _) = report_from_data(
        &[fixture("other-lab.xlsx")],
        &design,
        mapping,
        &root.join("xlsx"),
    );
    check_recognition(&workbook, &expected);
    check_confidence(&workbook, &expected);

    let (design, mapping) = other_lab(None, true);
    let (excel_csv, _) = report_from_data(
        &[fixture("other-lab_excel.csv")],
        &design,
        mapping,
        &root.join("csv"),
    );
    check_recognition(&excel_csv, &expected);
    check_confidence(&excel_csv, &expected);
    // The same statistics, whatever the participants are called in each source (`01` from
    // the folder names, `P01` in the workbook's column).
    let stats = |r: &analysis::report::Report| {
        let mut confusion = r.confusion.clone();
        for m in &mut confusion {
            if let Some(recognition) = &mut m.recognition {
                for (participant, _) in &mut recognition.differences {
                    *participant = participant.trim_start_matches('P').to_owned();
                }
            }
        }
        (
            confusion,
            r.analyses
                .iter()
                .map(|a| a.effects.clone())
                .collect::<Vec<_>>(),
        )
    };
    assert_eq!(stats(&folder), stats(&workbook));
    assert_eq!(stats(&folder), stats(&excel_csv));
    std::fs::remove_dir_all(&root).unwrap();
}

/// Without `--decimal ,`, a decimal comma is refused at its place, not read as text.
#[test]
fn a_decimal_comma_without_the_option_is_refused_at_its_place() {
    let (design, mapping) = other_lab(None, false);
    let root = std::env::temp_dir().join(format!("mien-decimal-{}", std::process::id()));
    let files = [fixture("other-lab_excel.csv")];
    let text = analysis::report::from_data::protocol_text(&files, &mapping, &design).unwrap();
    let protocol = protocols::parse_bytes(Path::new("protocol.toml"), text.as_bytes()).unwrap();
    let mut options = ReportOptions::new(root.clone());
    options.mapping = mapping;
    let error = run(&protocol, &files, &options, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("other-lab_excel.csv:2:5: column `confidence` holds"),
        "{error}"
    );
    assert!(error.contains("expected a number"), "{error}");
    let _ = std::fs::remove_dir_all(&root);
}
