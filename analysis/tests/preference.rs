//! The preference statistics against R: the exact binomial tests, Clopper–Pearson intervals
//! and Holm adjustment of `make_binomial_fixture.R` (R 4.2.2 `binom.test`, `p.adjust`).
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

use analysis::preference::{PairCount, binomial_two_sided, clopper_pearson, preferences};

fn close(ours: f64, r: f64, what: &str) {
    assert!(
        (ours - r).abs() <= 1e-9 * r.abs().max(1e-12) + 1e-15,
        "{what}: ours {ours}, R {r}"
    );
}

#[test]
fn binomial_tests_intervals_and_holm_equal_r() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/preference/binomial.expected.csv");
    let mut reader = csv::Reader::from_path(path).unwrap();
    let mut counts = Vec::new();
    let mut expected = Vec::new();
    for row in reader.records() {
        let row = row.unwrap();
        let number = |i: usize| row[i].parse::<f64>().unwrap();
        let (k, n) = (number(0) as u64, number(1) as u64);
        close(
            binomial_two_sided(k, n, 0.5),
            number(2),
            &format!("p of {k}/{n}"),
        );
        let (low, high) = clopper_pearson(k, n, 0.95);
        close(low, number(3), &format!("CI low of {k}/{n}"));
        close(high, number(4), &format!("CI high of {k}/{n}"));
        counts.push(PairCount {
            first: format!("x{k}"),
            second: format!("y{n}"),
            first_chosen: k,
            second_chosen: n - k,
            ties: 0,
        });
        expected.push(number(5));
    }
    assert_eq!(counts.len(), 10);
    for (pair, holm) in preferences(counts).iter().zip(expected) {
        close(
            pair.p_holm,
            holm,
            &format!("Holm p of {}", pair.count.first),
        );
    }
}
