//! Tests and means from a fit: likelihood-ratio tests per term (afex `mixed(method = "LRT")`),
//! Satterthwaite's df for t and F tests of a linear model (lmerTest; Kuznetsova, Brockhoff &
//! Christensen 2017, J. Stat. Softw. 82(13), §3.3–3.4), estimated marginal means and pairwise
//! contrasts (emmeans; Searle, Speed & Milliken 1980's population marginal means).

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF, FisherSnedecor, Normal, StudentsT};

use super::design::{Coding, Design, Family, VariableValue, model_row};
use super::{FitOptions, Fitted, fit_columns, model, optimize};

/// A likelihood-ratio test of one fixed term.
#[derive(Debug, Clone, Serialize)]
pub struct TermLrt {
    pub term: String,
    pub df: usize,
    pub chisq: f64,
    pub p: f64,
}

/// An F test of one fixed term with Satterthwaite's denominator df.
#[derive(Debug, Clone, Serialize)]
pub struct SatterthwaiteTest {
    pub term: String,
    pub num_df: usize,
    pub den_df: f64,
    #[serde(rename = "F")]
    pub f: f64,
    pub p: f64,
}

/// An estimated marginal mean (a probability for a GLMM).
#[derive(Debug, Clone, Serialize)]
pub struct MarginalMean {
    pub factor: String,
    pub level: String,
    pub estimate: f64,
    pub se: f64,
    /// The mean on the link scale (the logit for a GLMM; equal to `estimate` otherwise).
    pub link: f64,
    pub link_se: f64,
}

/// A pairwise contrast of marginal means, on the link scale (a log odds ratio for a GLMM).
#[derive(Debug, Clone, Serialize)]
pub struct Contrast {
    pub factor: String,
    pub contrast: String,
    pub estimate: f64,
    pub se: f64,
    pub z: f64,
    pub p: f64,
    pub p_bonferroni: f64,
    pub p_holm: f64,
    /// exp(estimate) for a GLMM: the odds ratio.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub odds_ratio: Option<f64>,
}

pub fn t_two_sided(t: f64, df: f64) -> f64 {
    StudentsT::new(0.0, 1.0, df).map_or(f64::NAN, |d| 2.0 * d.sf(t.abs()))
}

/// X without the columns of fixed term `term`.
fn without_term(design: &Design, term: usize) -> DMatrix<f64> {
    let keep: Vec<usize> = (0..design.x.ncols())
        .filter(|&j| design.x_term[j] != Some(term))
        .collect();
    design.x.select_columns(&keep)
}

/// Every fixed term's likelihood-ratio test: the model without the term's columns against
/// the full model, both by ML. A refit that fails, does not converge, or fits better than the
/// full model (an optimiser failure) gives a warning instead of a test.
pub fn likelihood_ratio_tests(design: &Design, options: FitOptions) -> (Vec<TermLrt>, Vec<String>) {
    let ml = FitOptions {
        reml: false,
        ..options
    };
    let full = match fit_columns(design, &design.x, ml, false) {
        Ok(f) => f,
        Err(e) => {
            return (
                Vec::new(),
                vec![format!(
                    "no likelihood-ratio tests: the ML fit of the full model failed: {e}"
                )],
            );
        }
    };
    let mut problems = Vec::new();
    if !full.converged {
        problems.push(
            "the ML fit of the full model for the likelihood-ratio tests did not converge"
                .to_owned(),
        );
    }
    let refits: Vec<Result<TermLrt, String>> = (0..design.fixed_terms.len())
        .into_par_iter()
        .map(|t| {
            let name = &design.fixed_terms[t].name;
            let reduced = fit_columns(design, &without_term(design, t), ml, false)
                .map_err(|e| format!("no likelihood-ratio test of `{name}`: the reduced model's fit failed: {e}"))?;
            if !reduced.converged {
                return Err(format!("no likelihood-ratio test of `{name}`: the model without it did not converge"));
            }
            let df = design.fixed_terms[t].columns.len();
            let chisq = reduced.criterion - full.criterion;
            if chisq < -1e-6 * full.criterion.abs().max(1.0) {
                return Err(format!("no likelihood-ratio test of `{name}`: the model without it fits better (χ² = {chisq:.3e}), an optimiser failure"));
            }
            let chisq = chisq.max(0.0);
            let p = ChiSquared::new(df as f64).map_or(f64::NAN, |d| d.sf(chisq));
            Ok(TermLrt {
                term: name.clone(),
                df,
                chisq,
                p,
            })
        })
        .collect();
    let mut tests = Vec::new();
    for r in refits {
        match r {
            Ok(t) => tests.push(t),
            Err(e) => problems.push(e),
        }
    }
    (tests, problems)
}

/// The pieces of Satterthwaite's approximation: the asymptotic covariance of the variance
/// parameters ψ = (θ, σ) and the Jacobian of Var(β̂) in ψ.
struct VarianceParameters {
    cov: DMatrix<f64>,
    jacobian: Vec<DMatrix<f64>>,
}

fn variance_parameters(design: &Design, fitted: &Fitted) -> Result<VarianceParameters, String> {
    let super::design::Outcome::Numeric(values) = &design.outcome else {
        return Err("not a linear model".into());
    };
    let y = &DVector::from_column_slice(values);
    let sigma = fitted.sigma.ok_or("not a linear model")?;
    let (n, p) = (design.x.nrows(), design.x.ncols());
    let nt = fitted.theta.len();
    let structure = &fitted.structure;
    let x = &design.x;
    let reml = fitted.reml;
    let mut criterion = |psi: &[f64]| {
        model::linear_solution(structure, x, y, &psi[..nt]).map_or(f64::INFINITY, |s| {
            model::linear_criterion_at_sigma(&s, n, p, reml, psi[nt])
        })
    };
    let mut psi = fitted.theta.clone();
    psi.push(sigma);
    let hessian = optimize::hessian(&mut criterion, &psi);
    let cov = (hessian * 0.5)
        .try_inverse()
        .ok_or("the criterion's Hessian in (θ, σ) is singular (a singular fit?)")?;
    let var_beta = |psi: &[f64]| -> Option<DMatrix<f64>> {
        model::linear_solution(structure, x, y, &psi[..nt])
            .map(|s| s.rx_inverse * (psi[nt] * psi[nt]))
    };
    let mut jacobian = Vec::with_capacity(psi.len());
    for k in 0..psi.len() {
        let h = 1e-4 * psi[k].abs().max(1e-2);
        let mut up = psi.clone();
        up[k] += h;
        let mut down = psi.clone();
        down[k] -= h;
        let (Some(a), Some(b)) = (var_beta(&up), var_beta(&down)) else {
            return Err("Var(β̂) cannot be evaluated near the optimum".into());
        };
        jacobian.push((a - b) / (2.0 * h));
    }
    Ok(VarianceParameters { cov, jacobian })
}

/// Satterthwaite's df of the contrast `l`: 2 (l'Cl)² / (g' Cov(ψ) g), g_k = l' J_k l.
fn contrast_df(l: &DVector<f64>, fitted: &Fitted, vp: &VarianceParameters) -> f64 {
    let variance = (l.transpose() * &fitted.cov_beta * l)[(0, 0)];
    let g = DVector::from_iterator(
        vp.jacobian.len(),
        vp.jacobian.iter().map(|j| (l.transpose() * j * l)[(0, 0)]),
    );
    let denominator = (g.transpose() * &vp.cov * &g)[(0, 0)];
    2.0 * variance * variance / denominator
}

/// Satterthwaite's df of each coefficient's t test (lmerTest's `summary`).
fn coefficient_df(design: &Design, fitted: &Fitted, vp: &VarianceParameters) -> Vec<f64> {
    let p = design.x.ncols();
    (0..p)
        .map(|j| {
            let mut l = DVector::zeros(p);
            l[j] = 1.0;
            contrast_df(&l, fitted, vp)
        })
        .collect()
}

/// lmerTest's type-III hypothesis matrix of every fixed term, in the fit's (sum-coded)
/// parameters (lmerTest 3.1 `get_contrasts_type3` / `extract_contrasts_type3`): from the
/// treatment-coded X_T and the over-parameterised indicator matrix rdX,
/// L = (X_T⁺ rdX)' with each term's columns made orthogonal (by least-squares residuals, in
/// decreasing order of degree) to those of the terms containing it, the rows named as X_T's
/// columns kept, each term's columns transposed, then mapped by X_T⁺ X. The F statistic does
/// not depend on the basis of a term's hypothesis; Satterthwaite's df of a term of several df
/// does, so the basis is lmerTest's.
fn type3_contrasts(design: &Design) -> Option<Vec<DMatrix<f64>>> {
    use super::design::{Scheme, recoded};
    if design.fixed_terms.len() <= 1 || design.x.ncols() <= 1 {
        return Some(type1_contrasts(design));
    }
    let (xt, t_names, t_term) = recoded(design, Scheme::Treatment);
    let (rd, rd_names, _) = recoded(design, Scheme::Indicators);
    let pinv = xt.clone().pseudo_inverse(1e-10).ok()?;
    let mut l = (&pinv * &rd).transpose();
    let terms = &design.fixed_terms;
    let variables_of = |t: usize| -> Vec<usize> { terms[t].parts.iter().map(|p| p.0).collect() };
    let mut order: Vec<usize> = (0..terms.len()).collect();
    order.sort_by_key(|&t| std::cmp::Reverse(terms[t].parts.len()));
    let columns_of = |t: usize| -> Vec<usize> {
        (0..t_term.len())
            .filter(|&j| t_term[j] == Some(t))
            .collect()
    };
    for &t in &order {
        let own = variables_of(t);
        let containing: Vec<usize> = (0..terms.len())
            .filter(|&u| {
                let other = variables_of(u);
                u != t && other.len() > own.len() && own.iter().all(|v| other.contains(v))
            })
            .flat_map(columns_of)
            .collect();
        if containing.is_empty() {
            continue;
        }
        let cols = columns_of(t);
        let a = l.select_columns(&containing);
        let y = l.select_columns(&cols);
        let fitted = &a * (a.clone().pseudo_inverse(1e-10).ok()? * &y);
        let residual = y - fitted;
        for (k, &c) in cols.iter().enumerate() {
            l.set_column(c, &residual.column(k));
        }
    }
    let rows: Vec<usize> = t_names
        .iter()
        .map(|name| rd_names.iter().position(|r| r == name))
        .collect::<Option<Vec<usize>>>()?;
    let l = l.select_rows(&rows);
    let map = &pinv * &design.x;
    let mut out = Vec::with_capacity(terms.len());
    for t in 0..terms.len() {
        let term_l = l.select_columns(&columns_of(t)).transpose();
        let keep: Vec<usize> = (0..term_l.nrows())
            .filter(|&i| term_l.row(i).iter().map(|v| v.abs()).sum::<f64>() > 1e-8)
            .collect();
        out.push(term_l.select_rows(&keep) * &map);
    }
    Some(out)
}

/// lmerTest's sequential (type I) hypotheses, which its type III falls back to for a model of
/// one term: the rows of the term's columns in t(L) of the Doolittle decomposition
/// X'X = LU (`doolittle`, entries below 1e-6 set to 0).
fn type1_contrasts(design: &Design) -> Vec<DMatrix<f64>> {
    let xtx = design.x.transpose() * &design.x;
    let p = xtx.nrows();
    let eps = 1e-6;
    let mut l = DMatrix::<f64>::identity(p, p);
    let mut u = DMatrix::<f64>::zeros(p, p);
    for i in 0..p {
        for j in 0..p {
            let mut v = xtx[(i, j)];
            for k in 0..i {
                v -= l[(i, k)] * u[(k, j)];
            }
            u[(i, j)] = v;
        }
        for j in i + 1..p {
            let mut v = xtx[(j, i)];
            for k in 0..i {
                v -= l[(j, k)] * u[(k, i)];
            }
            l[(j, i)] = if u[(i, i)].abs() < eps {
                0.0
            } else {
                v / u[(i, i)]
            };
        }
    }
    l.apply(|x| {
        if x.abs() < eps {
            *x = 0.0;
        }
    });
    let lt = l.transpose();
    (0..design.fixed_terms.len())
        .map(|t| {
            let rows: Vec<usize> = (0..p).filter(|&j| design.x_term[j] == Some(t)).collect();
            lt.select_rows(&rows)
        })
        .collect()
}

/// F tests of every fixed term with Satterthwaite's denominator df (lmerTest's `contestMD`):
/// the term's type-III hypothesis L ([`type3_contrasts`]), the eigen-decomposition of
/// L Var(β̂) L', one df per eigen-direction and the combined df `2E/(E − q)`,
/// E = Σ ν/(ν − 2).
///
/// Returns the F tests and each coefficient's t-test df (lmerTest's `summary`).
pub fn satterthwaite(
    design: &Design,
    fitted: &Fitted,
) -> Result<(Vec<SatterthwaiteTest>, Vec<f64>), String> {
    let vp = variance_parameters(design, fitted)?;
    let coefficient_df = coefficient_df(design, fitted, &vp);
    let hypotheses =
        type3_contrasts(design).ok_or("the type-III hypotheses could not be formed")?;
    let mut tests = Vec::new();
    for (term, l) in design.fixed_terms.iter().zip(&hypotheses) {
        let vl = l * &fitted.cov_beta * l.transpose();
        let eigen = nalgebra::SymmetricEigen::new(vl);
        let largest = eigen.eigenvalues.iter().copied().fold(0.0, f64::max);
        let tolerance = (f64::EPSILON.sqrt() * largest).max(0.0);
        let mut f = 0.0;
        let mut nus = Vec::new();
        for m in 0..eigen.eigenvalues.len() {
            let d = eigen.eigenvalues[m];
            if d <= tolerance {
                continue;
            }
            let direction = (eigen.eigenvectors.column(m).transpose() * l).transpose();
            let estimate = direction.dot(&fitted.beta);
            f += estimate * estimate / d;
            nus.push(contrast_df(&direction, fitted, &vp));
        }
        let q = nus.len();
        if q == 0 {
            continue;
        }
        f /= q as f64;
        let den_df = if q == 1 {
            nus[0]
        } else if nus.windows(2).all(|w| (w[1] - w[0]).abs() < 1e-8) {
            nus.iter().sum::<f64>() / q as f64
        } else if nus.iter().any(|&nu| nu <= 2.0) {
            2.0
        } else {
            let e: f64 = nus.iter().map(|&nu| nu / (nu - 2.0)).sum();
            2.0 * e / (e - q as f64)
        };
        let p_value = FisherSnedecor::new(q as f64, den_df).map_or(f64::NAN, |d| d.sf(f));
        tests.push(SatterthwaiteTest {
            term: term.name.clone(),
            num_df: q,
            den_df,
            f,
            p: p_value,
        });
    }
    Ok((tests, coefficient_df))
}

fn logistic(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// Marginal means of each factor in `factors` over the reference grid (every combination of
/// the fixed part's factors, equal weights; covariates at their mean), and their pairwise
/// contrasts with Bonferroni and Holm adjustment.
pub fn marginal_means(
    design: &Design,
    fitted: &Fitted,
    factors: &[String],
) -> Result<(Vec<MarginalMean>, Vec<Contrast>), String> {
    let in_fixed: Vec<usize> = {
        let mut v: Vec<usize> = design
            .fixed_terms
            .iter()
            .flat_map(|t| t.parts.iter().map(|(v, _)| *v))
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    };
    let grid_factors: Vec<(usize, usize)> = in_fixed
        .iter()
        .filter_map(|&v| match &design.variables[v].1 {
            Coding::Factor { levels } => Some((v, levels.len())),
            Coding::Numeric { .. } => None,
        })
        .collect();
    let normal = Normal::standard();
    let mut means = Vec::new();
    let mut contrasts = Vec::new();
    for name in factors {
        let Some(target) = grid_factors
            .iter()
            .position(|&(v, _)| design.variables[v].0 == *name)
        else {
            return Err(format!(
                "--emmeans {name}: `{name}` is not a factor of the fixed effects (factors: {})",
                grid_factors
                    .iter()
                    .map(|&(v, _)| design.variables[v].0.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        };
        let (target_variable, k) = grid_factors[target];
        let Coding::Factor { levels } = &design.variables[target_variable].1 else {
            continue;
        };
        // Σ over the grid of each level's model rows, then averaged.
        let mut rows = vec![DVector::zeros(design.x.ncols()); k];
        let mut counts = vec![0usize; k];
        let total: usize = grid_factors.iter().map(|&(_, k)| k).product();
        for cell in 0..total {
            let mut rest = cell;
            let mut chosen = vec![0usize; grid_factors.len()];
            for (g, &(_, k)) in grid_factors.iter().enumerate() {
                chosen[g] = rest % k;
                rest /= k;
            }
            let value = |v: usize| -> VariableValue {
                match &design.variables[v].1 {
                    Coding::Numeric { mean } => VariableValue::Number(*mean),
                    Coding::Factor { .. } => {
                        let g = grid_factors.iter().position(|&(w, _)| w == v).unwrap_or(0);
                        VariableValue::Level(chosen[g])
                    }
                }
            };
            let row = model_row(
                design.intercept,
                &design.fixed_terms,
                &design.variables,
                &value,
            );
            let level = chosen[target];
            rows[level] += DVector::from_vec(row);
            counts[level] += 1;
        }
        for (row, &c) in rows.iter_mut().zip(&counts) {
            *row /= c.max(1) as f64;
        }
        let link = |row: &DVector<f64>| -> (f64, f64) {
            let estimate = row.dot(&fitted.beta);
            let se = (row.transpose() * &fitted.cov_beta * row)[(0, 0)].sqrt();
            (estimate, se)
        };
        for (level, row) in levels.iter().zip(&rows) {
            let (estimate, se) = link(row);
            let (response, response_se) = match fitted.family {
                Family::Gaussian => (estimate, se),
                Family::Binomial => {
                    let p = logistic(estimate);
                    (p, p * (1.0 - p) * se)
                }
            };
            means.push(MarginalMean {
                factor: name.clone(),
                level: level.clone(),
                estimate: response,
                se: response_se,
                link: estimate,
                link_se: se,
            });
        }
        let mut pairs = Vec::new();
        for i in 0..k {
            for j in i + 1..k {
                let (estimate, se) = link(&(&rows[i] - &rows[j]));
                let z = estimate / se;
                let p = 2.0 * normal.sf(z.abs());
                pairs.push((format!("{} - {}", levels[i], levels[j]), estimate, se, z, p));
            }
        }
        let m = pairs.len();
        let raw: Vec<f64> = pairs.iter().map(|x| x.4).collect();
        let holm = crate::posthoc::holm_adjust(&raw);
        for ((contrast, estimate, se, z, p), holm) in pairs.into_iter().zip(holm) {
            contrasts.push(Contrast {
                factor: name.clone(),
                contrast,
                estimate,
                se,
                z,
                p,
                p_bonferroni: (p * m as f64).min(1.0),
                p_holm: holm,
                odds_ratio: (fitted.family == Family::Binomial).then(|| estimate.exp()),
            });
        }
    }
    Ok((means, contrasts))
}
