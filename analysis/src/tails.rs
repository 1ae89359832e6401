//! Upper-tail probabilities that never panic: statrs rejects non-finite arguments with a
//! panic inside `sf`, and degenerate data (a constant cell, zero variance of differences)
//! produce exactly such statistics.

use statrs::distribution::ContinuousCDF;

/// P(X > x): `NaN` for an undefined statistic, 0 for +∞, 1 for −∞.
pub fn upper<D: ContinuousCDF<f64, f64>>(distribution: &D, x: f64) -> f64 {
    if x.is_nan() {
        f64::NAN
    } else if x == f64::INFINITY {
        0.0
    } else if x == f64::NEG_INFINITY {
        1.0
    } else {
        distribution.sf(x)
    }
}
