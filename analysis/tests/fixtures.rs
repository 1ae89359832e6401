//! Every number of `analysis anova` against independent implementations: fixtures made by
//! `tests/fixtures/make_fixtures.py` with statsmodels AnovaRM, pingouin and scipy (see
//! `tests/fixtures/README.md`). Tolerance: 1e-9 relative or 1e-12 absolute.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use analysis::{AnalysisOptions, AnovaReport, Spec, analyze, load_csv};
use serde_json::Value;

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

fn close_to(actual: f64, expected: f64, relative: f64) -> bool {
    let diff = (actual - expected).abs();
    diff <= 1e-12 || diff <= relative * expected.abs()
}

/// scipy's `swilk` takes its normal quantiles from AS 111 (`_ppnd`, about 7 digits) and its
/// tail from AS 66 (`_alnorm`), where R's swilk.c, and we, use exact quantiles; W still agrees
/// to 1e-9, but the p-value, steep in W, only to about 1e-8.
const SHAPIRO_P_TOLERANCE: f64 = 2e-8;

struct Checker {
    name: String,
    failures: Vec<String>,
    compared: usize,
}

impl Checker {
    fn num(&mut self, what: &str, actual: f64, expected: &Value) {
        self.num_within(what, actual, expected, 1e-9);
    }

    fn num_within(&mut self, what: &str, actual: f64, expected: &Value, relative: f64) {
        let Some(expected) = expected.as_f64() else {
            self.failures.push(format!(
                "{}: {what}: expected value missing ({expected})",
                self.name
            ));
            return;
        };
        self.compared += 1;
        if !close_to(actual, expected, relative) {
            self.failures.push(format!(
                "{}: {what}: got {actual:e}, expected {expected:e} (rel {:.1e})",
                self.name,
                (actual - expected).abs() / expected.abs()
            ));
        }
    }
}

fn run(name: &str, simple: &[(&str, &str)]) -> (AnovaReport, Value) {
    let expected: Value = serde_json::from_str(
        &std::fs::read_to_string(fixture_dir().join(format!("{name}.expected.json"))).unwrap(),
    )
    .unwrap();
    let design = &expected["design"];
    let spec = Spec {
        subject: design["subject"].as_str().unwrap().to_owned(),
        within: design["within"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap().to_owned())
            .collect(),
        dv: design["dv"].as_str().unwrap().to_owned(),
        between: design["between"].as_str().map(str::to_owned),
        ..Spec::default()
    };
    let loaded = load_csv(&fixture_dir().join(format!("{name}.csv")), &spec)
        .unwrap_or_else(|e| panic!("{e}"));
    let options = AnalysisOptions {
        simple: simple
            .iter()
            .map(|(a, b)| ((*a).to_owned(), (*b).to_owned()))
            .collect(),
    };
    (analyze(&loaded, &spec, &options).unwrap(), expected)
}

fn check(name: &str, simple: &[(&str, &str)]) {
    let (report, expected) = run(name, simple);
    let mut c = Checker {
        name: name.to_owned(),
        failures: Vec::new(),
        compared: 0,
    };
    assert_eq!(
        report.n as u64,
        expected["n"].as_u64().unwrap(),
        "{name}: n"
    );
    let excluded: Vec<&str> = report
        .excluded
        .iter()
        .map(|e| e.participant.as_str())
        .collect();
    let expected_excluded: Vec<&str> = expected["excluded"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(excluded, expected_excluded, "{name}: excluded");
    // Level order as the fixture's (first appearance).
    for (factor, levels) in expected["design"]["levels"].as_object().unwrap() {
        let levels: Vec<&str> = levels
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        assert_eq!(
            report.design.levels[factor], levels,
            "{name}: levels of {factor}"
        );
    }

    let expected_effects = expected["effects"].as_array().unwrap();
    let names: Vec<&str> = report.effects.iter().map(|e| e.effect.as_str()).collect();
    let expected_names: Vec<&str> = expected_effects
        .iter()
        .map(|e| e["effect"].as_str().unwrap())
        .collect();
    assert_eq!(names, expected_names, "{name}: effects and their order");
    for (e, x) in report.effects.iter().zip(expected_effects) {
        let label = |what: &str| format!("{} {what}", e.effect);
        assert_eq!(
            e.df1 as u64,
            x["df1"].as_u64().unwrap(),
            "{name} {}",
            label("df1")
        );
        assert_eq!(
            e.df2 as u64,
            x["df2"].as_u64().unwrap(),
            "{name} {}",
            label("df2")
        );
        // pingouin's mixed ANOVA uses weighted means for a within main effect; with unequal
        // groups SPSS/afex type III differ, and the fixture gives those under `type3`.
        let sums = if x["type3"].is_object() {
            &x["type3"]
        } else {
            x
        };
        c.num(&label("ss_effect"), e.ss_effect, &sums["ss_effect"]);
        c.num(&label("ss_error"), e.ss_error, &sums["ss_error"]);
        c.num(&label("F"), e.f, &sums["F"]);
        c.num(&label("p"), e.p, &sums["p"]);
        if !x["type3"].is_object() {
            c.num(
                &label("partial_eta_sq"),
                e.partial_eta_sq,
                &x["partial_eta_sq"],
            );
            c.num(
                &label("generalized_eta_sq"),
                e.generalized_eta_sq,
                &x["generalized_eta_sq"],
            );
        }
        match (&e.mauchly, x["mauchly"].is_null()) {
            (None, true) => {
                if x["mauchly_undefined"].is_string() {
                    let note = e.mauchly_note.as_deref().unwrap_or("");
                    assert!(
                        note.contains("singular"),
                        "{name} {}: note {note:?}",
                        e.effect
                    );
                    assert!(
                        e.gg_applied,
                        "{name} {}: GG must be applied when Mauchly is undefined",
                        e.effect
                    );
                }
            }
            (Some(m), false) => {
                let xm = &x["mauchly"];
                c.num(&label("mauchly W"), m.w, &xm["W"]);
                c.num(&label("mauchly chi2"), m.chi2, &xm["chi2"]);
                assert_eq!(m.df as u64, xm["df"].as_u64().unwrap());
                c.num(&label("mauchly p (first order)"), m.p, &xm["p_first_order"]);
                c.num(
                    &label("mauchly p (second order, R car/afex)"),
                    m.p_second_order,
                    &xm["p_car"],
                );
            }
            (m, _) => c.failures.push(format!(
                "{name} {}: mauchly {m:?} vs {}",
                e.effect, x["mauchly"]
            )),
        }
        match (&e.epsilon, x["epsilon"].is_null()) {
            (None, true) => {}
            (Some(eps), false) => {
                let xe = &x["epsilon"];
                c.num(&label("gg"), eps.gg, &xe["gg"]);
                c.num(&label("hf"), eps.hf, &xe["hf"]);
                c.num(&label("hf_raw"), eps.hf_raw, &xe["hf_raw"]);
                c.num(&label("lower_bound"), eps.lower_bound, &xe["lower_bound"]);
                if xe["hf_lecoutre_raw"].is_number() {
                    c.num(
                        &label("hf_lecoutre_raw"),
                        eps.hf_lecoutre_raw,
                        &xe["hf_lecoutre_raw"],
                    );
                }
                let corrected = e.corrected.as_ref().unwrap();
                for (kind, test) in [
                    ("gg", &corrected.gg),
                    ("hf", &corrected.hf),
                    ("lower_bound", &corrected.lower_bound),
                ] {
                    let xt = &x["corrected"][kind];
                    c.num(&label(&format!("{kind} df1")), test.df1, &xt["df1"]);
                    c.num(&label(&format!("{kind} df2")), test.df2, &xt["df2"]);
                    if !x["type3"].is_object() {
                        c.num(&label(&format!("{kind} p")), test.p, &xt["p"]);
                    }
                }
            }
            (eps, _) => c.failures.push(format!(
                "{name} {}: epsilon {eps:?} vs {}",
                e.effect, x["epsilon"]
            )),
        }
    }

    let compare_pairs =
        |c: &mut Checker, actual: &[analysis::Pairwise], expected: &Value, what: &str| {
            let expected = expected.as_array().map(Vec::as_slice).unwrap_or_default();
            assert_eq!(actual.len(), expected.len(), "{name}: number of {what}");
            for x in expected {
                let within: Option<BTreeMap<String, String>> = x
                    .get("within_level_of")
                    .map(|w| serde_json::from_value(w.clone()).unwrap());
                let found = actual.iter().find(|p| {
                    p.factor == x["factor"]
                        && p.a == x["a"]
                        && p.b == x["b"]
                        && p.within_level_of == within
                });
                let Some(p) = found else {
                    c.failures.push(format!("{name}: {what} {x} not found"));
                    continue;
                };
                let label = format!("{what} {} {}-{} {:?}", p.factor, p.a, p.b, within);
                assert_eq!(p.df as u64, x["df"].as_u64().unwrap());
                for (field, value) in [
                    ("mean_diff", p.mean_diff),
                    ("se", p.se),
                    ("t", p.t),
                    ("p_unc", p.p_unc),
                    ("p_bonf", p.p_bonf),
                    ("p_holm", p.p_holm),
                    ("ci_low", p.ci_low),
                    ("ci_high", p.ci_high),
                ] {
                    c.num(&format!("{label} {field}"), value, &x[field]);
                }
            }
        };
    compare_pairs(&mut c, &report.pairwise, &expected["pairwise"], "pairwise");
    if !simple.is_empty() {
        compare_pairs(
            &mut c,
            &report.simple_pairwise,
            &expected["simple_pairwise"],
            "simple pairwise",
        );
    }

    let expected_sw = expected["shapiro_wilk"].as_array().unwrap();
    assert_eq!(
        report.shapiro_wilk.len(),
        expected_sw.len(),
        "{name}: Shapiro-Wilk cells"
    );
    for x in expected_sw {
        let cell: BTreeMap<String, String> = serde_json::from_value(x["cell"].clone()).unwrap();
        let s = report
            .shapiro_wilk
            .iter()
            .find(|s| s.cell == cell)
            .unwrap_or_else(|| panic!("{name}: no Shapiro-Wilk for {cell:?}"));
        match (s.w, s.p) {
            (Some(w), Some(p)) => {
                c.num(&format!("shapiro W {cell:?}"), w, &x["W"]);
                c.num_within(
                    &format!("shapiro p {cell:?}"),
                    p,
                    &x["p"],
                    SHAPIRO_P_TOLERANCE,
                );
            }
            _ => assert!(
                x["W"].is_null(),
                "{name}: Shapiro-Wilk undefined for {cell:?} but scipy has {}",
                x["W"]
            ),
        }
    }
    assert!(
        c.failures.is_empty(),
        "{} mismatches of {} numbers:\n{}",
        c.failures.len(),
        c.compared,
        c.failures.join("\n")
    );
    assert!(
        c.compared > 20,
        "{name}: only {} numbers compared",
        c.compared
    );
}

#[test]
fn one_way() {
    check("oneway", &[]);
}

#[test]
fn two_way_with_simple_effects() {
    check("twoway", &[("a", "b"), ("b", "a")]);
}

#[test]
fn three_way_n12_with_singular_interactions() {
    check("threeway_n12", &[]);
}

#[test]
fn three_way_n40() {
    check("threeway_n40", &[]);
}

#[test]
fn strong_sphericity_violation() {
    check("sphericity_violation", &[]);
    let (report, _) = run("sphericity_violation", &[]);
    let effect = &report.effects[0];
    assert!(effect.mauchly.as_ref().unwrap().p < 0.001);
    assert!(effect.gg_applied);
}

#[test]
fn mixed_design() {
    check("mixed", &[]);
}

#[test]
fn replicated_trials_missing_values_and_listwise_deletion() {
    check("replicates", &[("a", "b"), ("b", "a")]);
    let (report, _) = run("replicates", &[]);
    assert!(
        report.excluded[0].reason.contains("no data in cell"),
        "{:?}",
        report.excluded
    );
    assert!(report.rows_missing > 0);
}

#[test]
fn constant_cell_shapiro_is_undefined() {
    check("shapiro_constant", &[]);
    let (report, _) = run("shapiro_constant", &[]);
    assert!(
        report
            .shapiro_wilk
            .iter()
            .any(|s| s.note.as_deref().is_some_and(|n| n.contains("equal")))
    );
}

/// Friedman's test and the Wilcoxon signed-rank tests equal scipy's
/// (`make_nonparametric_fixture.py`): exact, permutation and normal-approximation cases.
#[test]
fn friedman_and_wilcoxon_equal_scipy() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/nonparametric.expected.json"),
    )
    .unwrap();
    let expected: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut methods = std::collections::BTreeSet::new();
    for (name, set) in expected["sets"].as_object().unwrap() {
        let rows: Vec<Vec<f64>> = set["values"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                r.as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect()
            })
            .collect();
        let (n, k) = (rows.len(), rows[0].len());
        let matrix = nalgebra::DMatrix::from_fn(n, k, |i, j| rows[i][j]);
        let f = analysis::nonparametric::friedman("x", &matrix).unwrap();
        let close = |a: f64, b: f64, what: &str| {
            assert!(
                (a - b).abs() <= 1e-8 * b.abs().max(1e-3),
                "{name} {what}: {a} vs {b}"
            );
        };
        close(f.chi2, set["friedman"]["chi2"].as_f64().unwrap(), "chi2");
        close(f.p, set["friedman"]["p"].as_f64().unwrap(), "friedman p");
        let levels: Vec<String> = (0..k).map(|i| i.to_string()).collect();
        let pairs = analysis::nonparametric::pairwise_signed_rank("x", &levels, &matrix);
        for w in set["wilcoxon"].as_array().unwrap() {
            let (a, b) = (w["a"].as_u64().unwrap(), w["b"].as_u64().unwrap());
            let s = pairs
                .iter()
                .find(|s| s.a == a.to_string() && s.b == b.to_string())
                .unwrap();
            close(s.statistic, w["statistic"].as_f64().unwrap(), "W");
            close(
                s.p,
                w["p"].as_f64().unwrap(),
                &format!("wilcoxon p {a}-{b} ({})", s.method),
            );
            methods.insert(s.method);
        }
    }
    assert_eq!(
        methods.into_iter().collect::<Vec<_>>(),
        ["exact", "normal", "permutation"]
    );
}
