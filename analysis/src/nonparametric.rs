//! Nonparametric tests for repeated measures, as `scipy.stats` computes them: Friedman's
//! test of a within factor on each participant's marginal means (`friedmanchisquare`: average
//! ranks within participants, the tie correction, χ² with k − 1 df) with Kendall's
//! W = χ² / (n (k − 1)), and Wilcoxon signed-rank tests of every pair of its levels
//! (`wilcoxon` defaults, scipy ≥ 1.15: `zero_method = "wilcox"` drops zero differences,
//! two-sided, no continuity correction, `method = "auto"`: for n ≤ 50 pairs without ties or
//! zeros the exact null distribution; with ties or zeros and n ≤ 13 the exact permutation
//! distribution of the signs over the observed ranks; otherwise the normal approximation with
//! the tie-corrected variance). Both are
//! tested against scipy (tests/fixtures/make_nonparametric_fixture.py). Hand-written: no
//! kept crate has either.

use nalgebra::DMatrix;
use serde::Serialize;
use statrs::distribution::{ChiSquared, Normal};

use crate::posthoc::{Adjustment, holm_adjust};
use crate::tails::upper;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Friedman {
    pub factor: String,
    pub n: usize,
    pub k: usize,
    pub chi2: f64,
    pub df: usize,
    pub p: f64,
    pub kendall_w: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SignedRank {
    pub factor: String,
    pub a: String,
    pub b: String,
    /// Pairs with a nonzero difference.
    pub n: usize,
    /// min(T+, T−), as scipy reports for a two-sided test.
    pub statistic: f64,
    pub p: f64,
    pub p_bonf: f64,
    pub p_holm: f64,
    /// How p was computed: `exact`, `permutation` or `normal`.
    pub method: &'static str,
}

impl SignedRank {
    pub fn p_adjusted(&self, adjustment: Adjustment) -> f64 {
        match adjustment {
            Adjustment::Bonferroni => self.p_bonf,
            Adjustment::Holm => self.p_holm,
        }
    }
}

/// 1-based ranks, ties given their average rank (scipy `rankdata(method="average")`), and the
/// tie sizes.
fn ranks(values: &[f64]) -> (Vec<f64>, Vec<usize>) {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let mut out = vec![0.0; values.len()];
    let mut ties = Vec::new();
    let mut start = 0;
    while start < order.len() {
        let mut end = start + 1;
        while end < order.len() && values[order[end]] == values[order[start]] {
            end += 1;
        }
        let average = (start + 1 + end) as f64 / 2.0;
        for &i in &order[start..end] {
            out[i] = average;
        }
        if end - start > 1 {
            ties.push(end - start);
        }
        start = end;
    }
    (out, ties)
}

/// Friedman's χ² and p for an n × k matrix (rows participants); `None` for k < 3 (scipy
/// refuses it too) or n < 2.
pub fn friedman(factor: &str, values: &DMatrix<f64>) -> Option<Friedman> {
    let (n, k) = values.shape();
    if k < 3 || n < 2 {
        return None;
    }
    let mut rank_sums = vec![0.0; k];
    let mut ties_total = 0.0;
    for row in 0..n {
        let row_values: Vec<f64> = values.row(row).iter().copied().collect();
        let (r, ties) = ranks(&row_values);
        for (sum, x) in rank_sums.iter_mut().zip(r) {
            *sum += x;
        }
        ties_total += ties.iter().map(|&t| (t * t * t - t) as f64).sum::<f64>();
    }
    let (nf, kf) = (n as f64, k as f64);
    let ssbn: f64 = rank_sums.iter().map(|s| s * s).sum();
    let c = 1.0 - ties_total / (nf * kf * (kf * kf - 1.0));
    let chi2 = (12.0 / (nf * kf * (kf + 1.0)) * ssbn - 3.0 * nf * (kf + 1.0)) / c;
    let df = k - 1;
    let p = ChiSquared::new(df as f64).map_or(f64::NAN, |d| upper(&d, chi2));
    Some(Friedman {
        factor: factor.to_owned(),
        n,
        k,
        chi2,
        df,
        p,
        kendall_w: chi2 / (nf * (kf - 1.0)),
    })
}

/// P(T ≤ t) under the exact null of the signed-rank statistic with n untied ranks 1..n:
/// the number of subsets of {1..n} with sum ≤ t over 2^n.
fn exact_cdf(n: usize, t: f64) -> f64 {
    let max = n * (n + 1) / 2;
    let mut counts = vec![0.0_f64; max + 1];
    counts[0] = 1.0;
    for rank in 1..=n {
        for sum in (rank..=max).rev() {
            counts[sum] += counts[sum - rank];
        }
    }
    let total: f64 = counts.iter().sum();
    let upto = (t.floor().max(0.0) as usize).min(max);
    counts[..=upto].iter().sum::<f64>() / total
}

/// Two-sided p of the signs of `ranks` flipped every way (2^m assignments): twice the smaller
/// tail at the observed T+, capped at 1 (scipy `permutation_test`, all resamples).
fn permutation_p(ranks: &[f64], r_plus: f64) -> f64 {
    let m = ranks.len();
    let total = 1u64 << m;
    let tolerance = 1e-9 * r_plus.abs().max(1.0);
    let (mut below, mut above) = (0u64, 0u64);
    for mask in 0..total {
        let t: f64 = (0..m)
            .filter(|i| mask >> i & 1 == 1)
            .map(|i| ranks[i])
            .sum();
        if t <= r_plus + tolerance {
            below += 1;
        }
        if t >= r_plus - tolerance {
            above += 1;
        }
    }
    (2.0 * below.min(above) as f64 / total as f64).min(1.0)
}

/// The two-sided Wilcoxon signed-rank test of paired samples `x` and `y`: (nonzero pairs,
/// min(T+, T−), p, method).
fn signed_rank(x: &[f64], y: &[f64]) -> (usize, f64, f64, &'static str) {
    let pairs = x.len();
    let all: Vec<f64> = x.iter().zip(y).map(|(a, b)| a - b).collect();
    let zeros = all.iter().filter(|d| **d == 0.0).count();
    let d: Vec<f64> = all.into_iter().filter(|d| *d != 0.0).collect();
    let n = d.len();
    if n == 0 {
        return (0, f64::NAN, f64::NAN, "normal");
    }
    let magnitudes: Vec<f64> = d.iter().map(|v| v.abs()).collect();
    let (r, ties) = ranks(&magnitudes);
    let r_plus: f64 = d
        .iter()
        .zip(&r)
        .filter(|(v, _)| **v > 0.0)
        .map(|(_, r)| r)
        .sum();
    let r_minus: f64 = d
        .iter()
        .zip(&r)
        .filter(|(v, _)| **v < 0.0)
        .map(|(_, r)| r)
        .sum();
    let statistic = r_plus.min(r_minus);
    let method = if pairs > 50 {
        "normal"
    } else if ties.is_empty() && zeros == 0 {
        "exact"
    } else if pairs <= 13 {
        "permutation"
    } else {
        "normal"
    };
    let p = match method {
        "exact" => (2.0 * exact_cdf(n, statistic)).min(1.0),
        "permutation" => permutation_p(&r, r_plus),
        _ => {
            let nf = n as f64;
            let mean = nf * (nf + 1.0) / 4.0;
            let tie_term: f64 = ties.iter().map(|&t| (t * t * t - t) as f64).sum::<f64>() / 48.0;
            let se = (nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - tie_term).sqrt();
            let z = (statistic - mean) / se;
            (2.0 * upper(&Normal::standard(), z.abs())).min(1.0)
        }
    };
    (n, statistic, p, method)
}

/// Signed-rank tests of every pair of columns (levels, named by `levels`), Bonferroni and
/// Holm adjusted over the factor's pairs.
pub fn pairwise_signed_rank(
    factor: &str,
    levels: &[String],
    values: &DMatrix<f64>,
) -> Vec<SignedRank> {
    let k = values.ncols();
    let m = k * (k.saturating_sub(1)) / 2;
    let mut out = Vec::with_capacity(m);
    for a in 0..k {
        for b in a + 1..k {
            let x: Vec<f64> = values.column(a).iter().copied().collect();
            let y: Vec<f64> = values.column(b).iter().copied().collect();
            let (n, statistic, p, method) = signed_rank(&x, &y);
            out.push(SignedRank {
                factor: factor.to_owned(),
                a: levels[a].clone(),
                b: levels[b].clone(),
                n,
                statistic,
                p,
                p_bonf: (p * m as f64).min(1.0),
                p_holm: f64::NAN,
                method,
            });
        }
    }
    let p: Vec<f64> = out.iter().map(|s| s.p).collect();
    for (s, holm) in out.iter_mut().zip(holm_adjust(&p)) {
        s.p_holm = holm;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn average_ranks_and_ties() {
        let (r, ties) = ranks(&[3.0, 1.0, 3.0, 2.0]);
        assert_eq!(r, vec![3.5, 1.0, 3.5, 2.0]);
        assert_eq!(ties, vec![2]);
    }

    #[test]
    fn the_exact_null_is_a_distribution() {
        // n = 3: sums 0..6 with counts 1,1,1,2,1,1,1 over 8.
        assert!((exact_cdf(3, 0.0) - 1.0 / 8.0).abs() < 1e-15);
        assert!((exact_cdf(3, 3.0) - 5.0 / 8.0).abs() < 1e-15);
        assert!((exact_cdf(3, 6.0) - 1.0).abs() < 1e-15);
    }
}
