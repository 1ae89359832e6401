//! `analysis anova` as a user runs it: files from other tools, and clear errors on bad input.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use std::path::PathBuf;
use std::process::{Command, Output};

fn analysis(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_analysis"))
        .args(args)
        .output()
        .expect("analysis runs")
}

struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("mien-analysis-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }
    fn file(&self, name: &str, contents: &[u8]) -> String {
        let path = self.0.join(name);
        std::fs::write(&path, contents).unwrap();
        path.to_string_lossy().into_owned()
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn fixture(name: &str) -> String {
    format!("{}/tests/fixtures/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn json_output_has_the_documented_schema() {
    let out = analysis(&[
        "anova",
        &fixture("twoway.csv"),
        "--subject",
        "participant",
        "--within",
        "a,b",
        "--dv",
        "score",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let effect = &json["effects"][2];
    assert_eq!(effect["effect"], "a:b");
    for key in [
        "df1",
        "df2",
        "ss_effect",
        "ss_error",
        "F",
        "p",
        "partial_eta_sq",
        "generalized_eta_sq",
        "mauchly",
        "epsilon",
        "corrected",
    ] {
        assert!(effect.get(key).is_some(), "effects[].{key}");
    }
    for key in ["W", "chi2", "df", "p"] {
        assert!(effect["mauchly"].get(key).is_some(), "mauchly.{key}");
    }
    for key in ["gg", "hf", "hf_raw", "lower_bound"] {
        assert!(effect["epsilon"].get(key).is_some(), "epsilon.{key}");
    }
    for kind in ["gg", "hf", "lower_bound"] {
        for key in ["df1", "df2", "p"] {
            assert!(
                effect["corrected"][kind].get(key).is_some(),
                "corrected.{kind}.{key}"
            );
        }
    }
    for key in [
        "factor",
        "a",
        "b",
        "mean_diff",
        "se",
        "t",
        "df",
        "p_unc",
        "p_bonf",
    ] {
        assert!(json["pairwise"][0].get(key).is_some(), "pairwise[].{key}");
    }
    assert_eq!(json["n"], 12);
    assert!(json["excluded"].as_array().unwrap().is_empty());
    assert!(json["shapiro_wilk"].as_array().unwrap().len() == 9);
}

#[test]
fn the_table_marks_greenhouse_geisser_effects() {
    let out = analysis(&[
        "anova",
        &fixture("threeway_n12.csv"),
        "--subject",
        "participant",
        "--within",
        "character,emotion,method",
        "--dv",
        "score",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    let line = text
        .lines()
        .find(|l| l.starts_with("character:emotion:method "))
        .unwrap();
    assert!(line.ends_with('*'), "{line}");
    assert!(text.contains("Mauchly undefined: the covariance matrix is singular because n − 1 = 11 < effect df = 36"), "{text}");
}

#[test]
fn bom_crlf_quotes_and_missing_values_from_other_tools() {
    let dir = TempDir::new("bom");
    let mut text = String::from("\u{feff}\"subject_nr\",cond,\"rt\"\r\n");
    let values = [
        [1.0, 2.5, 3.1],
        [2.0, 2.9, 4.2],
        [1.5, 2.0, 3.9],
        [1.2, 3.3, 3.0],
    ];
    for (s, row) in values.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            text += &format!("\"s{s}\",\"c{c}\",{v}\r\n");
        }
        // Trials with a missing response in every style a tool writes them.
        for missing in ["NA", "", "n/a", "."] {
            text += &format!("s{s},c0,{missing}\r\n");
        }
    }
    let path = dir.file("psychopy.csv", text.as_bytes());
    let out = analysis(&[
        "anova",
        &path,
        "--subject",
        "subject_nr",
        "--within",
        "cond",
        "--dv",
        "rt",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["n"], 4);
    assert_eq!(json["rows_missing"], 16);
    assert_eq!(json["effects"][0]["df1"], 2);
}

#[test]
fn where_filters_select_one_condition() {
    let out = analysis(&[
        "anova",
        &fixture("mixed.csv"),
        "--subject",
        "participant",
        "--within",
        "time",
        "--dv",
        "score",
        "--where",
        "group=g1",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["n"], 9);
}

fn fails_with(args: &[&str], says: &[&str]) {
    let out = analysis(args);
    assert!(!out.status.success(), "expected failure for {args:?}");
    assert!(out.stdout.is_empty(), "no partial output on failure");
    let message = stderr(&out);
    assert!(!message.contains("panicked"), "{message}");
    for s in says {
        assert!(message.contains(s), "expected {s:?} in {message}");
    }
}

#[test]
fn a_missing_column_is_named_with_a_suggestion() {
    let f = fixture("twoway.csv");
    fails_with(
        &[
            "anova",
            &f,
            "--subject",
            "participnt",
            "--within",
            "a,b",
            "--dv",
            "score",
        ],
        &[
            "twoway.csv",
            "no column `participnt`",
            "did you mean `participant`?",
            "the file's columns are: participant, a, b, score",
        ],
    );
}

#[test]
fn a_non_numeric_dv_is_located() {
    let dir = TempDir::new("text");
    let path = dir.file(
        "bad.csv",
        b"participant,cond,score\np1,a,1\np1,b,2\np2,a,3\np2,b,lots\n",
    );
    fails_with(
        &[
            "anova",
            &path,
            "--subject",
            "participant",
            "--within",
            "cond",
            "--dv",
            "score",
        ],
        &["bad.csv:5:3: column `score` holds `lots`, which is not a number"],
    );
}

#[test]
fn a_factor_with_one_level_is_refused() {
    fails_with(
        &[
            "anova",
            &fixture("mixed.csv"),
            "--subject",
            "participant",
            "--within",
            "group",
            "--dv",
            "score",
            "--where",
            "group=g1",
        ],
        &["within factor `group` has only one level (`g1`) after the --where filters"],
    );
}

#[test]
fn fewer_than_two_participants_is_refused() {
    let dir = TempDir::new("one");
    let path = dir.file("one.csv", b"participant,cond,score\np1,a,1\np1,b,2\n");
    fails_with(
        &[
            "anova",
            &path,
            "--subject",
            "participant",
            "--within",
            "cond",
            "--dv",
            "score",
        ],
        &["1 participant(s) with complete data, at least 2 are needed"],
    );
}

#[test]
fn a_missing_file_and_an_empty_file_are_reported() {
    fails_with(
        &[
            "anova",
            "no/such.csv",
            "--subject",
            "p",
            "--within",
            "c",
            "--dv",
            "y",
        ],
        &["no/such.csv: cannot read"],
    );
    let dir = TempDir::new("empty");
    let path = dir.file("empty.csv", b"");
    fails_with(
        &[
            "anova",
            &path,
            "--subject",
            "p",
            "--within",
            "c",
            "--dv",
            "y",
        ],
        &["empty.csv"],
    );
}

#[test]
fn a_between_factor_that_varies_within_a_participant_is_refused() {
    let dir = TempDir::new("between");
    let path = dir.file("b.csv", b"participant,cond,media,score\np1,a,image,1\np1,b,video,2\np2,a,image,3\np2,b,image,4\np3,a,video,1\np3,b,video,5\n");
    fails_with(
        &[
            "anova",
            &path,
            "--subject",
            "participant",
            "--within",
            "cond",
            "--between",
            "media",
            "--dv",
            "score",
        ],
        &["participant `p1` appears in more than one level of `media`"],
    );
}

#[test]
fn a_wide_spss_style_file_gives_the_same_anova_as_long_format() {
    // Pivot the long fixture to one row per participant, one `a1_b1`-style column per cell,
    // with an unrelated column on the side, as SPSS users keep them.
    let long = std::fs::read_to_string(fixture("twoway.csv")).unwrap();
    let mut cells: Vec<String> = Vec::new();
    let mut rows: Vec<(String, Vec<String>)> = Vec::new();
    for line in long.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let cell = format!("{}_{}", f[1], f[2]);
        if !cells.contains(&cell) {
            cells.push(cell.clone());
        }
        match rows.iter_mut().find(|r| r.0 == f[0]) {
            Some(row) => row.1.push(f[3].to_owned()),
            None => rows.push((f[0].to_owned(), vec![f[3].to_owned()])),
        }
    }
    let mut wide = format!("participant,age,{}\n", cells.join(","));
    for (p, values) in &rows {
        wide += &format!("{p},23,{}\n", values.join(","));
    }
    let dir = TempDir::new("wide");
    let path = dir.file("wide.csv", wide.as_bytes());
    let args = |file: &str, wide: bool| {
        let mut a = vec![
            "anova".to_owned(),
            file.to_owned(),
            "--subject".into(),
            "participant".into(),
            "--within".into(),
            "a,b".into(),
            "--dv".into(),
            "score".into(),
            "--json".into(),
        ];
        if wide {
            a.push("--wide".into());
        }
        a
    };
    let run = |a: Vec<String>| {
        let refs: Vec<&str> = a.iter().map(String::as_str).collect();
        let out = analysis(&refs);
        assert!(out.status.success(), "{}", stderr(&out));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let from_long = run(args(&fixture("twoway.csv"), false));
    let from_wide = run(args(&path, true));
    assert_eq!(from_long["effects"], from_wide["effects"]);
    assert_eq!(from_long["pairwise"], from_wide["pairwise"]);
    assert_eq!(from_wide["n"], 12);
}

/// `analysis power` writes its table, JSON and curves, prints the table, and refuses what it
/// cannot simulate with exit 1 and a message.
#[test]
fn power_writes_its_table_json_and_curves() {
    let dir = TempDir::new("power");
    let out_dir = dir.0.join("power");
    let out = analysis(&[
        "power",
        "--protocol",
        &fixture("power/oneway.toml"),
        "--n",
        "16,8",
        "--simulations",
        "200",
        "--out",
        out_dir.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("| effect | n = 8 | n = 16 |"), "{table}");
    let mut csv = csv::Reader::from_path(out_dir.join("power.csv")).unwrap();
    let rows: Vec<csv::StringRecord> = csv.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 2);
    assert_eq!(&rows[0][3], "level");
    assert_eq!(&rows[0][4], "8");
    let power: f64 = rows[1][8].parse().unwrap();
    assert!((0.5..1.0).contains(&power), "n = 16: {power}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("power.json")).unwrap())
            .unwrap();
    assert_eq!(json["simulations"], 200);
    assert_eq!(json["sample_sizes"], serde_json::json!([8, 16]));
    for figure in ["power_curve.png", "power_curve.svg", "power.md"] {
        assert!(
            std::fs::metadata(out_dir.join(figure)).unwrap().len() > 300,
            "{figure}"
        );
    }

    let no_effects = dir.file(
        "no-effects.toml",
        std::fs::read_to_string(fixture("power/oneway.toml"))
            .unwrap()
            .split("[simulation]")
            .next()
            .unwrap()
            .as_bytes(),
    );
    let out = analysis(&[
        "power",
        "--protocol",
        &no_effects,
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("no [simulation] table"),
        "{}",
        stderr(&out)
    );
    let out = analysis(&["power", "--n", "1", "--out", out_dir.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("--n 1"), "{}", stderr(&out));
}

/// `analysis anova` reads tab- and semicolon-separated files (the separator from the header
/// line) as it reads the CSV.
#[test]
fn anova_reads_tab_and_semicolon_separated_files() {
    let dir = TempDir::new("separators");
    let csv = std::fs::read_to_string(fixture("twoway.csv")).unwrap();
    let args = |file: &str| {
        analysis(&[
            "anova",
            file,
            "--subject",
            "participant",
            "--within",
            "a,b",
            "--dv",
            "score",
            "--json",
        ])
    };
    let reference = args(&fixture("twoway.csv"));
    assert!(reference.status.success(), "{}", stderr(&reference));
    for (name, separator) in [("twoway.tsv", "\t"), ("twoway_semicolons.csv", ";")] {
        let file = dir.file(name, csv.replace(',', separator).as_bytes());
        let out = args(&file);
        assert!(out.status.success(), "{name}: {}", stderr(&out));
        assert_eq!(out.stdout, reference.stdout, "{name}");
    }
}

/// The README's "Reanalysing another lab's data" commands: one `analysis report` on a folder
/// of per-participant TSV files without a protocol, and `analysis anova` on the same folder,
/// the participant read from the folder names.
#[test]
fn another_labs_folder_is_reported_and_analysed_in_one_command_each() {
    let dir = TempDir::new("other-lab");
    let out = dir.0.join("report");
    let folder = fixture("recognition/other-lab");
    let mut args: Vec<String> = [
        "report",
        folder.as_str(),
        "--path-pattern",
        "participant-{participant}/faces_task.tsv",
        "--subject",
        "participant",
        "--within",
        "emotion",
        "--choice",
        "response",
        "--target",
        "emotion",
        "--options",
        "anger,fear,happiness,sadness,other",
        "--slider",
        "confidence=0..100",
        "--quiet",
        "--out",
    ]
    .map(String::from)
    .to_vec();
    args.push(out.to_string_lossy().into_owned());
    for recode in [
        "ANG=anger",
        "FEA=fear",
        "HAP=happiness",
        "SAD=sadness",
        "Angry=anger",
        "Afraid=fear",
        "Happy=happiness",
        "Sad=sadness",
        "None of these=other",
    ] {
        args.push("--recode".into());
        args.push(recode.into());
    }
    let result = analysis(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(result.status.success(), "{}", stderr(&result));
    let protocol = std::fs::read_to_string(out.join("protocol.toml")).unwrap();
    assert!(
        protocol.contains("correct_factor = \"emotion\""),
        "{protocol}"
    );
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(results["participants"], 12);
    let expected: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(fixture("recognition/expected.json")).unwrap(),
    )
    .unwrap();
    let kappa = results["confusion"][0]["recognition"]["kappa"]
        .as_f64()
        .unwrap();
    assert!((kappa - expected["kappa"].as_f64().unwrap()).abs() < 1e-12);
    assert!(
        std::fs::read_to_string(out.join("report.md"))
            .unwrap()
            .contains("## Recognition")
    );

    // The same files' confidence ratings through `analysis anova`, as a glob the shell did
    // not expand.
    let glob = format!("{folder}/participant-*/faces_task.tsv");
    let f = confidence_f(&[
        &glob,
        "--path-pattern",
        "participant-{participant}/faces_task.tsv",
    ]);
    let theirs = statsmodels_confidence_f();
    assert!(
        (f - theirs).abs() <= 1e-9 * theirs,
        "F {f}, statsmodels {theirs}"
    );
}

/// `analysis anova` of the other lab's confidence ratings by emotion, reading `input`: F.
fn confidence_f(input: &[&str]) -> f64 {
    let mut args = vec!["anova"];
    args.extend(input);
    args.extend([
        "--subject",
        "participant",
        "--within",
        "emotion",
        "--dv",
        "confidence",
        "--json",
    ]);
    let out = analysis(&args);
    assert!(out.status.success(), "{input:?}: {}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["n"], 12, "{json}");
    json["effects"][0]["F"].as_f64().unwrap()
}

fn statsmodels_confidence_f() -> f64 {
    let expected: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(fixture("recognition/expected.json")).unwrap(),
    )
    .unwrap();
    expected["confidence_anova"]["F"].as_f64().unwrap()
}

/// `anova` reads a workbook and a semicolon file with decimal commas as it reads a CSV, and
/// points at a bad number in a decimal-comma file by file, line and column.
#[test]
fn anova_reads_workbooks_and_decimal_commas_with_located_errors() {
    let theirs = statsmodels_confidence_f();
    let workbook = fixture("recognition/other-lab.xlsx");
    let semicolons = fixture("recognition/other-lab_excel.csv");
    for input in [
        vec![workbook.as_str()],
        vec![semicolons.as_str(), "--decimal", ","],
    ] {
        let f = confidence_f(&input);
        assert!(
            (f - theirs).abs() <= 1e-9 * theirs,
            "{input:?}: F {f}, statsmodels {theirs}"
        );
    }
    let dir = TempDir::new("decimal");
    let bad = dir.file(
        "bad.csv",
        b"participant;emotion;confidence\nP1;a;1,5\nP1;b;2,5\nP2;a;1.234,5\nP2;b;3\n",
    );
    let out = analysis(&[
        "anova",
        &bad,
        "--subject",
        "participant",
        "--within",
        "emotion",
        "--dv",
        "confidence",
        "--decimal",
        ",",
    ]);
    assert_eq!(out.status.code(), Some(1));
    let message = stderr(&out);
    assert!(
        message.contains("bad.csv:4:3: column `confidence` holds `1.234,5`"),
        "{message}"
    );
}

/// A pattern that matches no file of a folder, and a file given by name that it does not
/// match, are refused with what was looked for.
#[test]
fn a_path_pattern_that_matches_nothing_is_refused() {
    let folder = fixture("recognition/other-lab");
    let common = [
        "--subject",
        "participant",
        "--within",
        "emotion",
        "--dv",
        "confidence",
    ];
    let refused = |input: &str, pattern: &str| {
        let mut args = vec!["anova", input, "--path-pattern", pattern];
        args.extend(common);
        let out = analysis(&args);
        assert_eq!(out.status.code(), Some(1));
        stderr(&out)
    };
    let message = refused(&folder, "subject-{participant}/x.tsv");
    assert!(
        message.contains("no data files found (looked for files matching --path-pattern `subject-{participant}/x.tsv`"),
        "{message}"
    );
    let file = fixture("recognition/other-lab/participant-01/faces_task.tsv");
    let message = refused(&file, "sub-{participant}/faces_task.tsv");
    assert!(
        message.contains("faces_task.tsv: the path does not match --path-pattern `sub-{participant}/faces_task.tsv`"),
        "{message}"
    );
    let out = analysis(&[
        "anova",
        file.as_str(),
        "--path-pattern",
        "{participant",
        "--subject",
        "p",
        "--within",
        "e",
        "--dv",
        "c",
    ]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "a malformed pattern is a usage error"
    );
    assert!(
        stderr(&out).contains("character 1: `{` is not closed"),
        "{}",
        stderr(&out)
    );
}

/// Data files larger together than the input limit are refused before anything is read, with
/// their size, the memory they would need and the flag that raises the limit (the flag itself:
/// `input::tests`). The file is sparse: 1.2 GB claimed, nothing on disk.
#[test]
fn data_files_beyond_the_input_limit_are_refused_before_reading() {
    let dir = TempDir::new("too-large");
    let participant = dir.0.join("miencap/sub-P01");
    std::fs::create_dir_all(&participant).unwrap();
    let big = participant.join("sub-P01_ses-1_trials.csv");
    std::fs::File::create(&big)
        .unwrap()
        .set_len(1_200_000_000)
        .unwrap();
    let results = dir.0.join("miencap").to_string_lossy().into_owned();
    let out = dir.0.join("report").to_string_lossy().into_owned();
    let refused = analysis(&["report", &results, "--out", &out, "--quiet"]);
    let message = stderr(&refused);
    assert_eq!(refused.status.code(), Some(1), "{message}");
    assert!(
        message.contains("sub-P01_ses-1_trials.csv: the data files are 1.2 GB together")
            && message.contains("a run reads at most 1.0 GB unless --max-input-mb raises it")
            && message.contains("may need 24.0 GB of memory")
            && message.contains("--max-input-mb 1200"),
        "{message}"
    );
    assert!(!message.contains("panicked"), "{message}");
    assert!(!std::path::Path::new(&out).exists(), "nothing written");
    let anova = analysis(&[
        "anova",
        &big.to_string_lossy(),
        "--subject",
        "participant_id",
        "--within",
        "emotion",
        "--dv",
        "rating_intensity",
    ]);
    assert_eq!(anova.status.code(), Some(1));
    assert!(
        stderr(&anova).contains("--max-input-mb"),
        "{}",
        stderr(&anova)
    );
}

fn mixed_fixture(name: &str) -> String {
    fixture(&format!("mixed/{name}.csv"))
}

#[test]
fn mixed_json_has_the_documented_keys_and_the_table_prints() {
    let data = mixed_fixture("cbpp");
    let formula = "cbind(incidence, size - incidence) ~ period + (1 | herd)";
    let out = analysis(&[
        "mixed",
        &data,
        "--formula",
        formula,
        "--family",
        "binomial",
        "--emmeans",
        "period",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "loglik",
        "-2loglik",
        "reml_criterion",
        "singular",
        "converged",
        "fixed",
        "random",
        "lrt",
        "satterthwaite",
        "emmeans",
        "contrasts",
        "warnings",
        "levels",
    ] {
        assert!(json.get(key).is_some(), "--json lacks `{key}`");
    }
    for key in ["term", "estimate", "se", "z", "p"] {
        assert!(json["fixed"][0].get(key).is_some(), "fixed[] lacks `{key}`");
    }
    for key in ["group", "term", "variance", "sd", "corr"] {
        assert!(
            json["random"][0].get(key).is_some(),
            "random[] lacks `{key}`"
        );
    }
    for key in ["term", "df", "chisq", "p"] {
        assert!(json["lrt"][0].get(key).is_some(), "lrt[] lacks `{key}`");
    }
    assert_eq!(json["levels"][0]["levels"][0], "p1");
    let table = analysis(&["mixed", &data, "--formula", formula, "--family", "binomial"]);
    assert!(table.status.success(), "{}", stderr(&table));
    let text = String::from_utf8_lossy(&table.stdout);
    for line in [
        "Laplace",
        "period: 1 = p1",
        "Random effects",
        "Likelihood-ratio tests",
    ] {
        assert!(text.contains(line), "the table lacks {line}:\n{text}");
    }
}

#[test]
fn mixed_refuses_bad_models_naming_the_term() {
    let sleep = mixed_fixture("sleepstudy_reml");
    fails_with(
        &[
            "mixed",
            &sleep,
            "--formula",
            "Reaction ~ Dayz + (1 | Subject)",
        ],
        &["`Dayz`", "did you mean `Days`"],
    );
    fails_with(
        &[
            "mixed",
            &sleep,
            "--formula",
            "Reaction ~ log(Days) + (1 | Subject)",
        ],
        &["column 12", "unknown function `log`"],
    );
    fails_with(
        &[
            "mixed",
            &sleep,
            "--formula",
            "Reaction ~ Days + (1 | Subject)",
            "--family",
            "binomial",
        ],
        &["sleepstudy_reml.csv:2:1", "neither 0 nor 1", "cbind"],
    );
    fails_with(
        &[
            "mixed",
            &sleep,
            "--formula",
            "Reaction ~ Days + (1 | Subject)",
            "--where",
            "Subject=308",
        ],
        &["`Subject`", "1 level"],
    );
    fails_with(
        &[
            "mixed",
            &sleep,
            "--formula",
            "Reaction ~ 1 + (1 + factor(Days) | Subject)",
        ],
        &["180 random effects (18 levels × 10 columns) for 180 observations"],
    );
    fails_with(
        &["mixed", &sleep, "--formula", "Reaction ~ Days"],
        &["no random-effects term"],
    );
    fails_with(
        &[
            "mixed",
            &sleep,
            "--formula",
            "Reaction ~ Reaction + (1 | Subject)",
        ],
        &["`Reaction` is the response and also a predictor"],
    );
}

#[test]
fn mixed_refuses_a_covariate_with_a_stray_text() {
    let dir = TempDir::new("mixed-stray");
    let mut text = String::from("y,x,g\n");
    for i in 0..40 {
        let x = if i == 17 {
            "?".to_owned()
        } else {
            (i % 7).to_string()
        };
        text.push_str(&format!("{},{x},g{}\n", i % 5, i % 8));
    }
    let file = dir.file("stray.csv", text.as_bytes());
    fails_with(
        &["mixed", &file, "--formula", "y ~ x + (1 | g)"],
        &["stray.csv:19:2", "`?` is not a number", "factor(x)"],
    );
}

#[test]
fn mixed_warns_of_complete_separation() {
    let dir = TempDir::new("mixed-separation");
    let mut text = String::from("y,cond,g\n");
    for i in 0..200 {
        // Every answer in condition a is 1.
        let (cond, y) = if i % 2 == 0 {
            ("a", 1)
        } else {
            ("b", (i / 2) % 3 % 2)
        };
        text.push_str(&format!("{y},{cond},g{}\n", i % 10));
    }
    let file = dir.file("separated.csv", text.as_bytes());
    let out = analysis(&[
        "mixed",
        &file,
        "--formula",
        "y ~ cond + (1 | g)",
        "--family",
        "binomial",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let warnings = json["warnings"].to_string();
    assert!(warnings.contains("complete separation"), "{warnings}");
}
