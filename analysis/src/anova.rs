//! Repeated-measures ANOVA for any number of within factors and at most one between factor,
//! by the multivariate (contrast) route.
//!
//! For each effect, every participant's cell vector is projected on the effect's orthonormal
//! contrasts ([`effect_contrasts`]); with `T` the n × k transformed data (k = effect df):
//! - SS_effect = n‖mean(T)‖² (one group); with groups, the type III hypothesis on the
//!   unweighted mean of the group means, ‖μ*‖² / ((1/g²) Σ 1/n_g) — SPSS GLM / afex type III;
//! - SS_effect×between = Σ n_g ‖mean_g − weighted mean‖²;
//! - SS_error = tr E, E = Σ_g Σ_{i∈g} (t_i − mean_g)(t_i − mean_g)ᵀ, and S = E / (N − g), the
//!   pooled within-group covariance from which sphericity is judged (as SPSS and afex do).
//!
//! This gives the univariate F of the classical sums-of-squares decomposition for balanced
//! within designs (Maxwell & Delaney, *Designing Experiments and Analyzing Data*, ch. 11–12),
//! and is checked against statsmodels AnovaRM and pingouin in `tests/fixtures.rs`.

use nalgebra::DMatrix;
use serde::Serialize;
use statrs::distribution::{ChiSquared, FisherSnedecor};

use crate::tails::upper;

use crate::design::{CellMeans, Effect, all_effects, effect_contrasts, effect_name};

/// Mauchly's test of sphericity (Mauchly 1940).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Mauchly {
    /// W = det(S) / (tr(S)/k)^k.
    #[serde(rename = "W")]
    pub w: f64,
    /// χ² = −(ν − (2k² + k + 2)/(6k)) ln W, ν = residual df (n − 1, or N − groups).
    pub chi2: f64,
    /// k(k + 1)/2 − 1.
    pub df: usize,
    /// First-order χ² p-value, as SPSS prints.
    pub p: f64,
    /// With the second-order term of Anderson (1958) as R's `mauchly.test` computes it on the
    /// full within design (R car::Anova, afex): R puts the number of within *cells* where
    /// Anderson has k in one term (`3p` in `w2`), so this matches R, not the textbook.
    pub p_second_order: f64,
}

/// Sphericity corrections ε.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Epsilon {
    /// Greenhouse & Geisser (1959): tr(S)² / (k tr(S²)).
    pub gg: f64,
    /// Huynh-Feldt capped at 1 (and floored at 1/k), used for the corrected test.
    pub hf: f64,
    /// Huynh & Feldt (1976), as SPSS: (N k ε_GG − 2) / (k (N − g − k ε_GG)).
    pub hf_raw: f64,
    /// Lecoutre (1991) correction, as R car/afex: ((N − g + 1) k ε_GG − 2) / (k (N − g − k ε_GG));
    /// equal to `hf_raw` without a between factor.
    pub hf_lecoutre_raw: f64,
    /// 1/k.
    pub lower_bound: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CorrectedTest {
    pub df1: f64,
    pub df2: f64,
    pub p: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Corrected {
    pub gg: CorrectedTest,
    pub hf: CorrectedTest,
    pub lower_bound: CorrectedTest,
}

/// One row of the ANOVA table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EffectResult {
    /// Factor names joined by `:` in `--within` order; an interaction with the between factor
    /// ends in `:<between>`.
    pub effect: String,
    pub df1: usize,
    pub df2: usize,
    pub ss_effect: f64,
    pub ss_error: f64,
    #[serde(rename = "F")]
    pub f: f64,
    pub p: f64,
    /// SS_effect / (SS_effect + SS_error), as SPSS.
    pub partial_eta_sq: f64,
    /// Olejnik & Algina (2003), as ez/afex/pingouin, with a manipulated between factor:
    /// SS_effect / (SS_effect + SS_subjects-within-groups + Σ all within error SS).
    pub generalized_eta_sq: f64,
    /// `None` for 1-df effects, the between effect, and when the test is undefined.
    pub mauchly: Option<Mauchly>,
    /// Why `mauchly` is `None`, when it is not simply a 1-df or between effect.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mauchly_note: Option<String>,
    pub epsilon: Option<Epsilon>,
    pub corrected: Option<Corrected>,
    /// True when sphericity cannot be assumed (Mauchly p < .05, or Mauchly undefined) and the
    /// Greenhouse-Geisser test is the one to report (marked `*`, as in the MienCap paper).
    pub gg_applied: bool,
}

/// Why an ANOVA cannot be computed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AnovaError {
    #[error("the analysis needs at least {} participants ({groups} group(s) + 1), but has {found}", groups + 1)]
    TooFewParticipants { found: usize, groups: usize },
    #[error(
        "within factor `{0}` has only one level ({1}); a repeated-measures factor needs at least two"
    )]
    OneLevel(String, String),
    #[error("between group `{0}` has no participants")]
    EmptyGroup(String),
    #[error("the data matrix has {got} columns but the design has {expected} cells")]
    Shape { got: usize, expected: usize },
}

/// Significance level for Mauchly's test when deciding whether to apply GG.
pub const SPHERICITY_ALPHA: f64 = 0.05;

struct Groups {
    members: Vec<Vec<usize>>,
}

impl Groups {
    fn of(data: &CellMeans) -> Self {
        let n = data.subjects.len();
        match &data.between {
            None => Self {
                members: vec![(0..n).collect()],
            },
            Some(b) => {
                let mut members = vec![Vec::new(); b.levels.len()];
                for (i, &g) in b.group_of.iter().enumerate() {
                    members[g].push(i);
                }
                Self { members }
            }
        }
    }
    fn count(&self) -> usize {
        self.members.len()
    }
}

/// Per-effect sums of squares and the pooled covariance of the transformed data.
struct Decomposition {
    k: usize,
    ss_effect: f64,
    ss_by_between: f64,
    ss_error: f64,
    pooled_cov: DMatrix<f64>,
}

fn decompose(t: &DMatrix<f64>, groups: &Groups) -> Decomposition {
    let k = t.ncols();
    let n_total: usize = groups.members.iter().map(Vec::len).sum();
    let g = groups.count();
    let means: Vec<DMatrix<f64>> = groups
        .members
        .iter()
        .map(|m| {
            let mut mean = DMatrix::zeros(1, k);
            for &i in m {
                mean += t.row(i);
            }
            mean / m.len() as f64
        })
        .collect();
    let unweighted = means.iter().fold(DMatrix::zeros(1, k), |acc, m| acc + m) / g as f64;
    let harmonic = groups
        .members
        .iter()
        .map(|m| 1.0 / m.len() as f64)
        .sum::<f64>()
        / (g * g) as f64;
    let ss_effect = unweighted.norm_squared() / harmonic;
    let weighted = groups
        .members
        .iter()
        .zip(&means)
        .fold(DMatrix::zeros(1, k), |acc, (m, mean)| {
            acc + mean * m.len() as f64
        })
        / n_total as f64;
    let ss_by_between = groups
        .members
        .iter()
        .zip(&means)
        .map(|(m, mean)| m.len() as f64 * (mean - &weighted).norm_squared())
        .sum();
    let mut error = DMatrix::zeros(k, k);
    for (m, mean) in groups.members.iter().zip(&means) {
        for &i in m {
            let d = t.row(i) - mean;
            error += d.transpose() * &d;
        }
    }
    let ss_error = error.trace();
    let pooled_cov = error / (n_total - g) as f64;
    Decomposition {
        k,
        ss_effect,
        ss_by_between,
        ss_error,
        pooled_cov,
    }
}

fn f_sf(f: f64, df1: f64, df2: f64) -> f64 {
    FisherSnedecor::new(df1, df2).map_or(f64::NAN, |d| upper(&d, f))
}

fn chi2_sf(x: f64, df: f64) -> f64 {
    ChiSquared::new(df).map_or(f64::NAN, |d| upper(&d, x))
}

/// Mauchly's W from the pooled covariance, or the reason it is undefined.
fn mauchly(
    s: &DMatrix<f64>,
    residual_df: usize,
    residual_label: &str,
    cells: usize,
) -> Result<Mauchly, String> {
    let k = s.nrows();
    if residual_df < k {
        return Err(format!(
            "undefined: the covariance matrix is singular because {residual_label} = {residual_df} < effect df = {k}"
        ));
    }
    let Some(cholesky) = s.clone().cholesky() else {
        return Err("undefined: the covariance matrix of the transformed data is singular (the data are collinear)".to_owned());
    };
    let log_det: f64 = 2.0
        * cholesky
            .l_dirty()
            .diagonal()
            .iter()
            .take(k)
            .map(|d| d.ln())
            .sum::<f64>();
    let kf = k as f64;
    let log_w = log_det - kf * (s.trace() / kf).ln();
    let nu = residual_df as f64;
    let correction = (2.0 * kf * kf + kf + 2.0) / (6.0 * kf);
    let chi2 = -(nu - correction) * log_w;
    let df = k * (k + 1) / 2 - 1;
    let p = chi2_sf(chi2, df as f64);
    // R stats:::mauchly.test.SSD: rho, w2, and the blend of χ²(f) and χ²(f + 4) tails; R's
    // w2 has the SSD's dimension (the number of cells) in its `3p` term.
    let rho = 1.0 - correction / nu;
    let cells = cells as f64;
    let w2 = (kf + 2.0)
        * (kf - 1.0)
        * (kf - 2.0)
        * (2.0 * kf.powi(3) + 6.0 * kf * kf + 3.0 * cells + 2.0)
        / (288.0 * (nu * kf * rho).powi(2));
    let p_second_order = p + w2 * (chi2_sf(chi2, df as f64 + 4.0) - p);
    Ok(Mauchly {
        w: log_w.exp(),
        chi2,
        df,
        p,
        p_second_order,
    })
}

fn epsilon(s: &DMatrix<f64>, n_total: usize, groups: usize) -> Epsilon {
    let k = s.nrows() as f64;
    let trace = s.trace();
    let gg = trace * trace / (k * s.norm_squared());
    let (n, g) = (n_total as f64, groups as f64);
    let denominator = k * (n - g - k * gg);
    // With more effect df than residual df the HF estimate has no finite value; it is then
    // taken as its limit and capped like any other estimate above 1.
    let raw = |numerator: f64| {
        if denominator > 0.0 {
            numerator / denominator
        } else {
            f64::INFINITY
        }
    };
    let hf_raw = raw(n * k * gg - 2.0);
    let hf_lecoutre_raw = raw((n - g + 1.0) * k * gg - 2.0);
    Epsilon {
        gg,
        hf: hf_raw.min(1.0),
        hf_raw,
        hf_lecoutre_raw,
        lower_bound: 1.0 / k,
    }
}

fn corrected(f: f64, df1: usize, df2: usize, eps: &Epsilon) -> Corrected {
    let test = |e: f64| CorrectedTest {
        df1: df1 as f64 * e,
        df2: df2 as f64 * e,
        p: f_sf(f, df1 as f64 * e, df2 as f64 * e),
    };
    Corrected {
        gg: test(eps.gg),
        hf: test(eps.hf),
        lower_bound: test(eps.lower_bound),
    }
}

/// The full ANOVA table: the between effect (if any), then each within effect (main effects,
/// then 2-way, 3-way …), each followed by its interaction with the between factor.
pub fn rm_anova(data: &CellMeans) -> Result<Vec<EffectResult>, AnovaError> {
    let n = data.subjects.len();
    let cells = data.n_cells();
    if data.values.ncols() != cells || data.values.nrows() != n {
        return Err(AnovaError::Shape {
            got: data.values.ncols(),
            expected: cells,
        });
    }
    for f in &data.factors {
        if f.levels.len() < 2 {
            return Err(AnovaError::OneLevel(f.name.clone(), f.levels.join(", ")));
        }
    }
    let groups = Groups::of(data);
    if let Some(b) = &data.between
        && let Some(empty) = groups.members.iter().position(Vec::is_empty)
    {
        return Err(AnovaError::EmptyGroup(b.levels[empty].clone()));
    }
    let g = groups.count();
    if n < g + 1 || n < 2 {
        return Err(AnovaError::TooFewParticipants {
            found: n,
            groups: g,
        });
    }
    let residual_df = n - g;
    let residual_label = if g > 1 { "N − groups" } else { "n − 1" };

    // Between-participants part: each participant's grand mean, scaled to the cell space.
    let total = &data.values * DMatrix::from_element(cells, 1, 1.0 / (cells as f64).sqrt());
    let between_part = decompose(&total, &groups);
    let ss_subjects_within_groups = between_part.ss_error;

    let effects: Vec<(Effect, Decomposition)> = all_effects(data.factors.len())
        .into_iter()
        .map(|effect| {
            let t = &data.values * effect_contrasts(&data.factors, &effect);
            let d = decompose(&t, &groups);
            (effect, d)
        })
        .collect();
    let all_within_error: f64 = effects.iter().map(|(_, d)| d.ss_error).sum();
    let ges = |ss: f64| ss / (ss + ss_subjects_within_groups + all_within_error);

    let mut rows = Vec::new();
    let row = |name: String, df1: usize, df2: usize, ss: f64, ss_error: f64| {
        let f = (ss / df1 as f64) / (ss_error / df2 as f64);
        EffectResult {
            effect: name,
            df1,
            df2,
            ss_effect: ss,
            ss_error,
            f,
            p: f_sf(f, df1 as f64, df2 as f64),
            partial_eta_sq: ss / (ss + ss_error),
            generalized_eta_sq: ges(ss),
            mauchly: None,
            mauchly_note: None,
            epsilon: None,
            corrected: None,
            gg_applied: false,
        }
    };
    if let Some(b) = &data.between {
        rows.push(row(
            b.name.clone(),
            g - 1,
            residual_df,
            between_part.ss_by_between,
            between_part.ss_error,
        ));
    }
    for (effect, d) in &effects {
        let name = effect_name(&data.factors, effect);
        let df2 = d.k * residual_df;
        let (sphericity, eps) = if d.k > 1 {
            (
                Some(mauchly(&d.pooled_cov, residual_df, residual_label, cells)),
                Some(epsilon(&d.pooled_cov, n, g)),
            )
        } else {
            (None, None)
        };
        let mut within_rows = vec![row(name.clone(), d.k, df2, d.ss_effect, d.ss_error)];
        if let Some(b) = &data.between {
            within_rows.push(row(
                format!("{name}:{}", b.name),
                d.k * (g - 1),
                df2,
                d.ss_by_between,
                d.ss_error,
            ));
        }
        for r in &mut within_rows {
            if let (Some(sphericity), Some(eps)) = (&sphericity, &eps) {
                r.corrected = Some(corrected(r.f, r.df1, r.df2, eps));
                r.epsilon = Some(eps.clone());
                match sphericity {
                    Ok(m) => {
                        r.gg_applied = m.p < SPHERICITY_ALPHA;
                        r.mauchly = Some(m.clone());
                    }
                    Err(note) => {
                        r.gg_applied = true;
                        r.mauchly_note = Some(note.clone());
                    }
                }
            }
        }
        rows.extend(within_rows);
    }
    Ok(rows)
}
