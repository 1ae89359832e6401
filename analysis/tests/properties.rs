//! Invariances every correct RM-ANOVA has, checked on random data.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use analysis::design::{CellMeans, WithinFactor};
use analysis::rm_anova;
use nalgebra::DMatrix;
use proptest::prelude::*;

fn design(n: usize, shape: &[usize], values: Vec<f64>) -> CellMeans {
    let cells: usize = shape.iter().product();
    CellMeans {
        subjects: (0..n).map(|i| format!("p{i}")).collect(),
        factors: shape
            .iter()
            .enumerate()
            .map(|(f, &l)| WithinFactor {
                name: format!("f{f}"),
                levels: (0..l).map(|x| format!("l{x}")).collect(),
            })
            .collect(),
        between: None,
        values: DMatrix::from_fn(n, cells, |i, c| values[i * cells + c]),
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-300) || (a - b).abs() < 1e-12
}

fn arb_data() -> impl Strategy<Value = (usize, Vec<usize>, Vec<f64>)> {
    (
        4usize..9,
        prop::sample::select(vec![vec![3], vec![2, 3], vec![3, 2, 2], vec![4, 3]]),
    )
        .prop_flat_map(|(n, shape)| {
            let cells: usize = shape.iter().product();
            (
                Just(n),
                Just(shape),
                prop::collection::vec(-50.0f64..50.0, n * cells),
            )
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn invariant_under_permuting_participants((n, shape, values) in arb_data(), seed in any::<u64>()) {
        let data = design(n, &shape, values);
        let mut order: Vec<usize> = (0..n).collect();
        // A seeded rotation and swap: enough to reorder every row.
        order.rotate_left((seed as usize) % n);
        order.swap(0, n - 1);
        let mut permuted = data.clone();
        permuted.values = DMatrix::from_fn(n, data.values.ncols(), |i, c| data.values[(order[i], c)]);
        for (a, b) in rm_anova(&data).unwrap().iter().zip(rm_anova(&permuted).unwrap().iter()) {
            prop_assert!(close(a.f, b.f) && close(a.p, b.p), "{} {} vs {} {}", a.f, a.p, b.f, b.p);
        }
    }

    #[test]
    fn invariant_under_relabelling_levels((n, shape, values) in arb_data()) {
        let data = design(n, &shape, values);
        // Reverse the level order of the first factor: move each cell to its mirrored index.
        let levels0 = shape[0];
        let rest: usize = shape[1..].iter().product();
        let mut relabelled = data.clone();
        relabelled.values = DMatrix::from_fn(n, data.values.ncols(), |i, c| {
            let (l0, r) = (c / rest, c % rest);
            data.values[(i, (levels0 - 1 - l0) * rest + r)]
        });
        for (a, b) in rm_anova(&data).unwrap().iter().zip(rm_anova(&relabelled).unwrap().iter()) {
            prop_assert!(close(a.f, b.f) && close(a.p, b.p));
            if let (Some(x), Some(y)) = (&a.epsilon, &b.epsilon) {
                prop_assert!(close(x.gg, y.gg));
            }
        }
    }

    #[test]
    fn a_participant_constant_changes_no_within_effect((n, shape, values) in arb_data(), shift in -100.0f64..100.0) {
        let data = design(n, &shape, values);
        let mut shifted = data.clone();
        for c in 0..shifted.values.ncols() {
            shifted.values[(0, c)] += shift;
        }
        for (a, b) in rm_anova(&data).unwrap().iter().zip(rm_anova(&shifted).unwrap().iter()) {
            prop_assert!(close(a.ss_effect, b.ss_effect) && close(a.ss_error, b.ss_error) && close(a.f, b.f), "{}", a.effect);
        }
    }

    #[test]
    fn epsilons_lie_between_the_lower_bound_and_one((n, shape, values) in arb_data()) {
        let data = design(n, &shape, values);
        for e in rm_anova(&data).unwrap() {
            if let Some(eps) = e.epsilon {
                let k = e.df1 as f64;
                prop_assert!(eps.gg >= 1.0 / k - 1e-12 && eps.gg <= 1.0 + 1e-12, "gg {}", eps.gg);
                prop_assert!(eps.hf >= eps.gg - 1e-12 && eps.hf <= 1.0, "hf {}", eps.hf);
                prop_assert!((eps.lower_bound - 1.0 / k).abs() < 1e-15);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Degenerate data (few distinct values, constant participants) never panics anywhere.
    #[test]
    fn degenerate_data_never_panics(n in 2usize..6, pick in prop::collection::vec(0u8..3, 2 * 6 * 3)) {
        let shape = [2usize, 3];
        let cells = 6;
        let values: Vec<f64> = (0..n * cells).map(|i| f64::from(pick[i % pick.len()])).collect();
        let data = design(n, &shape, values);
        let _ = rm_anova(&data);
        for f in 0..2 {
            let _ = analysis::posthoc::pairwise(&data, f);
        }
        let _ = analysis::normality::shapiro_by_cell(&data);
        let constant = design(n, &shape, vec![1.0; n * cells]);
        let _ = rm_anova(&constant);
        let _ = analysis::posthoc::pairwise(&constant, 0);
    }
}

mod loaders {
    use super::*;
    use analysis::report::ReportOptions;
    use analysis::{Spec, load_csv};

    fn spec() -> Spec {
        Spec {
            subject: "participant".into(),
            within: vec!["a".into(), "b".into()],
            dv: "score".into(),
            ..Spec::default()
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(96))]

        /// Arbitrary bytes after a plausible header, or mangled versions of a real file: the
        /// loaders return an error or data, never panic.
        #[test]
        fn csv_loaders_never_panic(body in prop::collection::vec(any::<u8>(), 0..400), cut in 0usize..2000, flip in 0usize..2000, byte in any::<u8>()) {
            let dir = std::env::temp_dir().join(format!("mien-fuzzish-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join("x_trials.csv");
            let mut real = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/twoway.csv")).unwrap();
            let at = flip % real.len();
            real[at] = byte;
            real.truncate(cut % (real.len() + 1));
            for bytes in [[b"participant,a,b,score\n".as_slice(), &body].concat(), real] {
                std::fs::write(&path, &bytes).unwrap();
                let _ = load_csv(&path, &spec());
                let _ = load_csv(&path, &Spec { wide_separator: Some("_".into()), ..spec() });
                let options = ReportOptions::new(dir.join("out"));
                let _ = analysis::report::run(&protocols::miencap().unwrap(), std::slice::from_ref(&path), &options, &mut |_| {});
            }
        }
    }
}
