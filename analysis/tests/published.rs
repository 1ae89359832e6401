//! Published values reproduced at their printed precision.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use analysis::design::{CellMeans, WithinFactor};
use analysis::rm_anova;
use nalgebra::DMatrix;

fn round(x: f64, digits: i32) -> f64 {
    let scale = 10f64.powi(digits);
    (x * scale).round() / scale
}

/// Max & Onghena's SPSS example (5 subjects × 3 conditions), as quoted in
/// shared/notes/statistics.md: F(2,8) = 4.725, p = .044; Mauchly W = .424, χ²(2) = 2.578;
/// ε GG = .634, HF = .795, LB = .500; GG df 1.269/5.075, p = .077; HF df 1.590/6.361,
/// p = .060; LB p = .095. The printed Mauchly p (.273) is the source's rounding or typo: the
/// χ² tail of 2.578 on 2 df is .276, which is what we (and numpy/scipy) give.
#[test]
fn max_and_onghena_spss_example() {
    let rows = [
        [100.0, 90.0, 130.0],
        [90.0, 100.0, 100.0],
        [110.0, 110.0, 109.0],
        [100.0, 90.0, 109.0],
        [100.0, 100.0, 130.0],
    ];
    let data = CellMeans {
        subjects: (1..=5).map(|i| format!("s{i}")).collect(),
        factors: vec![WithinFactor {
            name: "condition".into(),
            levels: vec!["c1".into(), "c2".into(), "c3".into()],
        }],
        between: None,
        values: DMatrix::from_fn(5, 3, |i, j| rows[i][j]),
    };
    let effects = rm_anova(&data).unwrap();
    let e = &effects[0];
    assert_eq!((e.df1, e.df2), (2, 8));
    assert_eq!(round(e.f, 3), 4.725);
    assert_eq!(round(e.p, 3), 0.044);
    let m = e.mauchly.as_ref().unwrap();
    assert_eq!(round(m.w, 3), 0.424);
    assert_eq!(round(m.chi2, 3), 2.578);
    assert_eq!(m.df, 2);
    assert_eq!(round(m.p, 3), 0.276);
    let eps = e.epsilon.as_ref().unwrap();
    assert_eq!(round(eps.gg, 3), 0.634);
    assert_eq!(round(eps.hf, 3), 0.795);
    assert_eq!(round(eps.lower_bound, 3), 0.5);
    let c = e.corrected.as_ref().unwrap();
    assert_eq!(
        (round(c.gg.df1, 3), round(c.gg.df2, 3), round(c.gg.p, 3)),
        (1.269, 5.075, 0.077)
    );
    assert_eq!(
        (round(c.hf.df1, 3), round(c.hf.df2, 3), round(c.hf.p, 3)),
        (1.590, 6.361, 0.060)
    );
    assert_eq!(round(c.lower_bound.p, 3), 0.095);
    // Not violated at .05, so the uncorrected test is the one to report.
    assert!(!e.gg_applied);
}
