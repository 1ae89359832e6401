//! Assumption checks per cell: Shapiro-Wilk normality and boxplot outliers.

use std::collections::BTreeMap;

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, Normal};

use crate::design::CellMeans;

/// Shapiro-Wilk W and p by Royston's approximation (Royston 1992, 1995: algorithm AS R94), as
/// R's `shapiro.test` (swilk.c) and scipy's `shapiro` (swilk.f) compute it. Written by hand:
/// no maintained Rust crate implements AS R94.
///
/// `Err` with the reason when the test is undefined: fewer than 3 or more than 5000 values,
/// or all values equal (R stops there; scipy returns W = 1, p = 1, which is no test).
pub fn shapiro_wilk(values: &[f64]) -> Result<(f64, f64), String> {
    let n = values.len();
    if n < 3 {
        return Err(format!("undefined: needs at least 3 values, has {n}"));
    }
    if n > 5000 {
        return Err(format!(
            "undefined: AS R94 is valid for at most 5000 values, has {n}"
        ));
    }
    if values.iter().any(|v| !v.is_finite()) {
        return Err("undefined: the cell has a non-finite value".to_owned());
    }
    let mut x = values.to_vec();
    x.sort_by(f64::total_cmp);
    let range = x[n - 1] - x[0];
    if range < 1e-19 * x[n - 1].abs().max(1.0) {
        return Err("undefined: all values in the cell are equal".to_owned());
    }
    let a = coefficients(n);
    // a[i] for i in 1..=nn2 is the weight of the i-th smallest (negated) and i-th largest value.
    let weight = |i: usize| -> f64 {
        // 0-based position i in the sorted sample.
        let j = n - 1 - i;
        if i < j {
            -a[i + 1]
        } else if i > j {
            a[j + 1]
        } else {
            0.0
        }
    };
    let xs: Vec<f64> = x.iter().map(|v| v / range).collect();
    let mean_a = (0..n).map(weight).sum::<f64>() / n as f64;
    let mean_x = xs.iter().sum::<f64>() / n as f64;
    let (mut ssa, mut ssx, mut sax) = (0.0, 0.0, 0.0);
    for (i, xi) in xs.iter().enumerate() {
        let asa = weight(i) - mean_a;
        let xsx = xi - mean_x;
        ssa += asa * asa;
        ssx += xsx * xsx;
        sax += asa * xsx;
    }
    // 1 − W, computed this way to keep precision when W is close to 1 (swilk.c).
    let ssassx = (ssa * ssx).sqrt();
    let w1 = (ssassx - sax) * (ssassx + sax) / (ssa * ssx);
    let w = 1.0 - w1;
    Ok((w, p_value(n, w, w1)))
}

/// Polynomial c[0] + c[1] x + c[2] x² + … (swilk.c `poly`).
fn poly(c: &[f64], x: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, &ci| acc * x + ci)
}

fn standard_normal() -> Normal {
    // Mean 0, sd 1 is always a valid normal distribution.
    Normal::standard()
}

/// The AS R94 coefficients a[1..=n/2] (index 0 unused).
fn coefficients(n: usize) -> Vec<f64> {
    const C1: [f64; 6] = [0.0, 0.221157, -0.147981, -2.07119, 4.434685, -2.706056];
    const C2: [f64; 6] = [0.0, 0.042981, -0.293762, -1.752461, 5.682633, -3.582633];
    let nn2 = n / 2;
    let mut a = vec![0.0; nn2 + 1];
    if n == 3 {
        a[1] = std::f64::consts::FRAC_1_SQRT_2;
        return a;
    }
    let an = n as f64;
    let normal = standard_normal();
    let m: Vec<f64> = (0..=nn2)
        .map(|i| {
            if i == 0 {
                0.0
            } else {
                normal.inverse_cdf((i as f64 - 0.375) / (an + 0.25))
            }
        })
        .collect();
    let summ2 = 2.0 * m[1..].iter().map(|v| v * v).sum::<f64>();
    let ssumm2 = summ2.sqrt();
    let rsn = 1.0 / an.sqrt();
    let a1 = poly(&C1, rsn) - m[1] / ssumm2;
    let (first_plain, fac) = if n > 5 {
        let a2 = -m[2] / ssumm2 + poly(&C2, rsn);
        let fac = ((summ2 - 2.0 * m[1] * m[1] - 2.0 * m[2] * m[2])
            / (1.0 - 2.0 * a1 * a1 - 2.0 * a2 * a2))
            .sqrt();
        a[2] = a2;
        (3, fac)
    } else {
        (
            2,
            ((summ2 - 2.0 * m[1] * m[1]) / (1.0 - 2.0 * a1 * a1)).sqrt(),
        )
    };
    a[1] = a1;
    for i in first_plain..=nn2 {
        a[i] = -m[i] / fac;
    }
    a
}

fn p_value(n: usize, w: f64, w1: f64) -> f64 {
    const G: [f64; 2] = [-2.273, 0.459];
    const C3: [f64; 4] = [0.544, -0.39978, 0.025054, -6.714e-4];
    const C4: [f64; 4] = [1.3822, -0.77857, 0.062767, -0.0020322];
    const C5: [f64; 4] = [-1.5861, -0.31082, -0.083751, 0.0038915];
    const C6: [f64; 3] = [-0.4803, -0.082676, 0.0030302];
    if n == 3 {
        // Exact for n = 3: (6/π)(asin √W − π/3).
        let p = 6.0 / std::f64::consts::PI * (w.sqrt().asin() - std::f64::consts::FRAC_PI_3);
        return p.max(0.0);
    }
    let an = n as f64;
    let mut y = w1.ln();
    let (mean, sd) = if n <= 11 {
        let gamma = poly(&G, an);
        if y >= gamma {
            return 1e-99; // swilk.c: p is effectively 0.
        }
        y = -(gamma - y).ln();
        (poly(&C3, an), poly(&C4, an).exp())
    } else {
        let xx = an.ln();
        (poly(&C5, xx), poly(&C6, xx).exp())
    };
    crate::tails::upper(&standard_normal(), (y - mean) / sd)
}

/// Shapiro-Wilk for one cell (one group's cell in a mixed design).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellNormality {
    /// Factor → level, including the between factor when there is one.
    pub cell: BTreeMap<String, String>,
    pub n: usize,
    #[serde(rename = "W")]
    pub w: Option<f64>,
    pub p: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// Boxplot outliers of one cell, as SPSS EXAMINE marks them: beyond 1.5 IQR from the hinges
/// ("outliers", o) and beyond 3 IQR ("extreme", *). Quartiles by Tukey's hinges, as SPSS
/// boxplots draw them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellOutliers {
    pub cell: BTreeMap<String, String>,
    pub q1: f64,
    pub q3: f64,
    /// Participant ids beyond 1.5 IQR but within 3 IQR.
    pub outliers: Vec<String>,
    /// Participant ids beyond 3 IQR.
    pub extreme: Vec<String>,
}

/// Tukey's hinges: medians of the lower and upper halves, each including the median when n
/// is odd.
fn hinges(sorted: &[f64]) -> (f64, f64) {
    let n = sorted.len();
    let median = |s: &[f64]| {
        let m = s.len();
        if m % 2 == 1 {
            s[m / 2]
        } else {
            (s[m / 2 - 1] + s[m / 2]) / 2.0
        }
    };
    let half = n.div_ceil(2);
    (median(&sorted[..half]), median(&sorted[n - half..]))
}

/// One cell's values for one group of participants.
struct CellValues {
    /// Factor → level, including the between factor when there is one.
    label: BTreeMap<String, String>,
    /// (value, participant index), in participant order.
    values: Vec<(f64, usize)>,
}

/// Every cell, per between group when there is one.
fn cells(data: &CellMeans) -> Vec<CellValues> {
    let group_count = data.between.as_ref().map_or(1, |b| b.levels.len());
    let mut out = Vec::new();
    for group in 0..group_count {
        let in_group = |i: &usize| {
            data.between
                .as_ref()
                .is_none_or(|b| b.group_of[*i] == group)
        };
        let members: Vec<usize> = (0..data.subjects.len()).filter(in_group).collect();
        for cell in 0..data.n_cells() {
            let mut label: BTreeMap<String, String> = data.cell_label(cell).into_iter().collect();
            if let Some(b) = &data.between {
                label.insert(b.name.clone(), b.levels[group].clone());
            }
            let values = members
                .iter()
                .map(|&i| (data.values[(i, cell)], i))
                .collect();
            out.push(CellValues { label, values });
        }
    }
    out
}

/// Shapiro-Wilk for every cell.
pub fn shapiro_by_cell(data: &CellMeans) -> Vec<CellNormality> {
    cells(data)
        .into_iter()
        .map(
            |CellValues {
                 label: cell,
                 values,
             }| {
                let values: Vec<f64> = values.iter().map(|v| v.0).collect();
                let (w, p, note) = match shapiro_wilk(&values) {
                    Ok((w, p)) => (Some(w), Some(p), None),
                    Err(note) => (None, None, Some(note)),
                };
                CellNormality {
                    cell,
                    n: values.len(),
                    w,
                    p,
                    note,
                }
            },
        )
        .collect()
}

/// Boxplot outliers for every cell that has any.
pub fn outliers_by_cell(data: &CellMeans) -> Vec<CellOutliers> {
    cells(data)
        .into_iter()
        .filter_map(
            |CellValues {
                 label: cell,
                 mut values,
             }| {
                if values.len() < 3 {
                    return None;
                }
                values.sort_by(|x, y| x.0.total_cmp(&y.0));
                let sorted: Vec<f64> = values.iter().map(|v| v.0).collect();
                let (q1, q3) = hinges(&sorted);
                let iqr = q3 - q1;
                let beyond = |v: f64, k: f64| v < q1 - k * iqr || v > q3 + k * iqr;
                let extreme: Vec<String> = values
                    .iter()
                    .filter(|v| beyond(v.0, 3.0))
                    .map(|v| data.subjects[v.1].clone())
                    .collect();
                let outliers: Vec<String> = values
                    .iter()
                    .filter(|v| beyond(v.0, 1.5) && !beyond(v.0, 3.0))
                    .map(|v| data.subjects[v.1].clone())
                    .collect();
                (!outliers.is_empty() || !extreme.is_empty()).then_some(CellOutliers {
                    cell,
                    q1,
                    q3,
                    outliers,
                    extreme,
                })
            },
        )
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_and_tiny_samples_are_undefined() {
        assert!(
            shapiro_wilk(&[1.0, 1.0, 1.0, 1.0])
                .unwrap_err()
                .contains("equal")
        );
        assert!(
            shapiro_wilk(&[1.0, 2.0])
                .unwrap_err()
                .contains("at least 3")
        );
    }

    #[test]
    fn n_equal_3_uses_the_exact_p() {
        // Equally spaced values: W = 1, p = 1.
        let (w, p) = shapiro_wilk(&[1.0, 2.0, 3.0]).unwrap();
        assert!((w - 1.0).abs() < 1e-12 && (p - 1.0).abs() < 1e-9, "{w} {p}");
    }

    #[test]
    fn hinges_follow_tukey() {
        assert_eq!(hinges(&[1.0, 2.0, 3.0, 4.0, 5.0]), (2.0, 4.0));
        assert_eq!(hinges(&[1.0, 2.0, 3.0, 4.0]), (1.5, 3.5));
    }
}
