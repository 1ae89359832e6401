//! The criteria a fit minimises, as plain functions of the parameters (Bates et al. 2015).
//!
//! - Linear: penalized least squares for given θ, then the profiled deviance (ML, eq. 34) or
//!   the REML criterion (eq. 41): with L L' = Λ'Z'ZΛ + I, R_X'R_X = X'X − R_ZX'R_ZX and r² the
//!   penalized residual sum of squares,
//!   `−2ℓ(θ) = log|L|² + n(1 + log(2πr²/n))`,
//!   `−2ℓ_R(θ) = log|L|² + log|R_X|² + (n−p)(1 + log(2πr²/(n−p)))`.
//! - Binomial (logit): for given (θ, β), penalized iteratively reweighted least squares finds
//!   the conditional mode u* of the spherical random effects; the Laplace approximation of the
//!   deviance (lme4's `glmer`, nAGQ = 1; Bates et al. 2015 and lme4's `laplaceDeviance`) is
//!   `−2 Σ log p(y | u*) + ‖u*‖² + log|L|²`, L from the weights at the mode, p(y | u) the
//!   binomial probability including its binomial coefficient.

use nalgebra::{Cholesky, DMatrix, DVector};

use super::factor::{Factor, Structure, ZLambda};

/// The solution of the penalized least-squares problem for one θ.
#[derive(Debug, Clone)]
pub struct Solution {
    pub beta: DVector<f64>,
    pub u: DVector<f64>,
    /// Penalized residual sum of squares ‖y − Xβ − ZΛu‖² + ‖u‖².
    pub pwrss: f64,
    /// log |L|².
    pub logdet_l: f64,
    /// log |R_X|².
    pub logdet_rx: f64,
    /// (R_X'R_X)⁻¹: the covariance of β̂ divided by σ².
    pub rx_inverse: DMatrix<f64>,
}

/// The joint Newton step for (u, β) given the weighted system; `None` if R_X is singular.
struct JointStep {
    du: DVector<f64>,
    dbeta: DVector<f64>,
    logdet_rx: f64,
    rx_inverse: DMatrix<f64>,
}

fn joint_step(
    zl: &ZLambda,
    factor: &Factor,
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    g_u: &DVector<f64>,
    g_beta: &DVector<f64>,
) -> Option<JointStep> {
    let cu = factor.forward_vector(g_u);
    let rzx = factor.forward(&zl.t_times_matrix(w, x));
    let xtwx = match w {
        Some(w) => {
            let mut wx = x.clone();
            for (i, &wi) in w.iter().enumerate() {
                wx.row_mut(i).scale_mut(wi);
            }
            x.transpose() * wx
        }
        None => x.transpose() * x,
    };
    let schur = xtwx - rzx.transpose() * &rzx;
    let rx = Cholesky::new(schur)?;
    let logdet_rx = 2.0 * rx.l().diagonal().iter().map(|d| d.ln()).sum::<f64>();
    let dbeta = rx.solve(&(g_beta - rzx.transpose() * &cu));
    let du = factor.backward_vector(&(cu - &rzx * &dbeta));
    Some(JointStep {
        du,
        dbeta,
        logdet_rx,
        rx_inverse: rx.inverse(),
    })
}

/// The linear model's penalized least squares for θ.
pub fn linear_solution(
    structure: &Structure,
    x: &DMatrix<f64>,
    y: &DVector<f64>,
    theta: &[f64],
) -> Option<Solution> {
    let zl = structure.z_lambda(theta);
    let factor = zl.factor(None)?;
    let g_u = zl.t_times(y.as_slice());
    let g_beta = x.transpose() * y;
    let step = joint_step(&zl, &factor, x, None, &g_u, &g_beta)?;
    let fitted = x * &step.dbeta + zl.times(&step.du);
    let pwrss = (y - fitted).norm_squared() + step.du.norm_squared();
    Some(Solution {
        beta: step.dbeta,
        u: step.du,
        pwrss,
        logdet_l: factor.logdet,
        logdet_rx: step.logdet_rx,
        rx_inverse: step.rx_inverse,
    })
}

/// −2 log-likelihood (ML) or the REML criterion of a solution.
pub fn linear_criterion(s: &Solution, n: usize, p: usize, reml: bool) -> f64 {
    let tau = std::f64::consts::TAU;
    if reml {
        let m = (n - p) as f64;
        s.logdet_l + s.logdet_rx + m * (1.0 + (tau * s.pwrss / m).ln())
    } else {
        let m = n as f64;
        s.logdet_l + m * (1.0 + (tau * s.pwrss / m).ln())
    }
}

/// The REML or ML criterion as a function of (θ, σ) — not profiled over σ — which lmerTest
/// differentiates for Satterthwaite's df (Kuznetsova et al. 2017, §3.3).
pub fn linear_criterion_at_sigma(s: &Solution, n: usize, p: usize, reml: bool, sigma: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let m = if reml { (n - p) as f64 } else { n as f64 };
    let rx = if reml { s.logdet_rx } else { 0.0 };
    s.logdet_l + rx + m * (tau * sigma * sigma).ln() + s.pwrss / (sigma * sigma)
}

/// Binomial responses: successes and trials per row.
#[derive(Debug, Clone)]
pub struct Counts {
    pub successes: Vec<f64>,
    pub trials: Vec<f64>,
    /// Σ log C(trials, successes), the binomial coefficients' part of log p(y | u).
    pub log_choose: f64,
}

impl Counts {
    pub fn new(successes: Vec<f64>, trials: Vec<f64>) -> Self {
        use statrs::function::gamma::ln_gamma;
        let log_choose = successes
            .iter()
            .zip(&trials)
            .map(|(&y, &m)| ln_gamma(m + 1.0) - ln_gamma(y + 1.0) - ln_gamma(m - y + 1.0))
            .sum();
        Self {
            successes,
            trials,
            log_choose,
        }
    }

    /// −2 Σ (y log μ + (m − y) log(1 − μ)) from η, without the binomial coefficients, and
    /// μ per row. With e = exp(−|η|) and softplus(η) = max(η, 0) + log(1 + e), the term is
    /// y η − m softplus(η): one exp and one log per row.
    fn deviance_and_mu(&self, eta: &DVector<f64>, mu: &mut [f64]) -> f64 {
        let mut total = 0.0;
        for (i, &t) in eta.iter().enumerate() {
            let e = (-t.abs()).exp();
            let softplus = t.max(0.0) + e.ln_1p();
            total += self.successes[i] * t - self.trials[i] * softplus;
            mu[i] = if t >= 0.0 {
                1.0 / (1.0 + e)
            } else {
                e / (1.0 + e)
            };
        }
        -2.0 * total
    }
}

fn logistic(eta: f64) -> f64 {
    if eta >= 0.0 {
        1.0 / (1.0 + (-eta).exp())
    } else {
        let e = eta.exp();
        e / (1.0 + e)
    }
}

/// The conditional mode of u for one (θ, β), or of (u, β) jointly.
#[derive(Debug, Clone)]
pub struct Mode {
    pub u: DVector<f64>,
    pub beta: DVector<f64>,
    /// The Laplace approximation of −2 log-likelihood.
    pub deviance: f64,
    pub converged: bool,
    /// The linear predictor at the mode.
    pub eta: DVector<f64>,
    /// L at the mode's weights.
    pub factor: Factor,
}

/// PIRLS: Newton steps with step halving on the penalized deviance
/// −2 Σ log p(y | u) + ‖u‖². With `update_beta` the fixed effects move too (lme4's first
/// stage, nAGQ = 0); otherwise β is held.
pub fn pirls(
    zl: &ZLambda,
    x: &DMatrix<f64>,
    counts: &Counts,
    beta: &DVector<f64>,
    start_u: &DVector<f64>,
    update_beta: bool,
) -> Option<Mode> {
    let n = x.nrows();
    let mut u = start_u.clone();
    let mut beta = beta.clone();
    // Xβ is fixed while only u moves.
    let fixed_part = (!update_beta).then(|| x * &beta);
    let eta_of = |u: &DVector<f64>, beta: &DVector<f64>| match &fixed_part {
        Some(xb) => xb + zl.times(u),
        None => x * beta + zl.times(u),
    };
    let mut mu = vec![0.0; n];
    let mut mu_next = vec![0.0; n];
    let mut eta = eta_of(&u, &beta);
    let mut pd = counts.deviance_and_mu(&eta, &mut mu) + u.norm_squared();
    let mut converged = false;
    let mut w = vec![0.0; n];
    let mut r = vec![0.0; n];
    let weights = |mu: &[f64], w: &mut [f64], r: &mut [f64]| {
        for i in 0..n {
            w[i] = (counts.trials[i] * mu[i] * (1.0 - mu[i])).max(1e-300);
            r[i] = counts.successes[i] - counts.trials[i] * mu[i];
        }
    };
    for _ in 0..100 {
        weights(&mu, &mut w, &mut r);
        let factor = zl.factor(Some(&w))?;
        let g_u = zl.t_times(&r) - &u;
        let (du, dbeta) = if update_beta {
            let g_beta = x.transpose() * DVector::from_column_slice(&r);
            let step = joint_step(zl, &factor, x, Some(&w), &g_u, &g_beta)?;
            (step.du, step.dbeta)
        } else {
            (
                factor.backward_vector(&factor.forward_vector(&g_u)),
                DVector::zeros(beta.len()),
            )
        };
        let mut scale = 1.0;
        let mut improved = false;
        for _ in 0..30 {
            let u_next = &u + &du * scale;
            let beta_next = &beta + &dbeta * scale;
            let eta_next = eta_of(&u_next, &beta_next);
            let pd_next = counts.deviance_and_mu(&eta_next, &mut mu_next) + u_next.norm_squared();
            if pd_next.is_finite() && pd_next <= pd + 1e-10 * pd.abs().max(1.0) {
                let change = pd - pd_next;
                u = u_next;
                beta = beta_next;
                eta = eta_next;
                pd = pd_next;
                std::mem::swap(&mut mu, &mut mu_next);
                improved = true;
                let size = du.amax().max(dbeta.amax()) * scale;
                if size < 1e-11 || change.abs() < 1e-14 * pd.abs().max(1.0) {
                    converged = true;
                }
                break;
            }
            scale *= 0.5;
        }
        if converged || !improved {
            converged = converged || du.amax().max(dbeta.amax()) < 1e-8;
            break;
        }
    }
    // The Laplace deviance with the weights at the mode.
    weights(&mu, &mut w, &mut r);
    let factor = zl.factor(Some(&w))?;
    let deviance = pd - 2.0 * counts.log_choose + factor.logdet;
    Some(Mode {
        u,
        beta,
        deviance,
        converged,
        eta,
        factor,
    })
}

/// The gradient in β of the Laplace deviance at a mode, and the Schur complement
/// S = X'WX − X'WZΛ (Λ'Z'WZΛ + I)⁻¹ Λ'Z'WX (half the Hessian of the penalized deviance in β
/// with u profiled out: Newton's matrix for β).
///
/// With u* the mode and H = Λ'Z'WZΛ + I: the penalized deviance's part is −2X'(y − mμ) by the
/// envelope theorem; log|H| changes through the weights, ∂w_i/∂η_i = m μ(1−μ)(1−2μ), along
/// dη/dβ = X + ZΛ du*/dβ with du*/dβ = −H⁻¹Λ'Z'WX (the mode condition differentiated), so
/// ∂log|H|/∂β_k = Σ_i ∂w_i/∂η_i · h_i · (dη/dβ)_ik, h_i = (ZΛ H⁻¹ Λ'Z')_ii.
pub fn beta_gradient(
    zl: &ZLambda,
    x: &DMatrix<f64>,
    counts: &Counts,
    mode: &Mode,
    with_schur: bool,
) -> (DVector<f64>, Option<DMatrix<f64>>) {
    let n = x.nrows();
    let mut w = vec![0.0; n];
    let mut dw = vec![0.0; n];
    let mut residual = DVector::zeros(n);
    for i in 0..n {
        let mu = logistic(mode.eta[i]);
        w[i] = counts.trials[i] * mu * (1.0 - mu);
        dw[i] = w[i] * (1.0 - 2.0 * mu);
        residual[i] = counts.successes[i] - counts.trials[i] * mu;
    }
    let leverages = zl.leverages(&mode.factor);
    let a = zl.t_times_matrix(Some(&w), x);
    let h_inv_a = mode.factor.backward(&mode.factor.forward(&a));
    let mut deta = x.clone();
    for j in 0..x.ncols() {
        let shift = zl.times(&h_inv_a.column(j).into_owned());
        let mut column = deta.column_mut(j);
        column -= shift;
    }
    let mut gradient = x.transpose() * residual * -2.0;
    for i in 0..n {
        let s = dw[i] * leverages[i];
        if s != 0.0 {
            for k in 0..x.ncols() {
                gradient[k] += s * deta[(i, k)];
            }
        }
    }
    let schur = with_schur.then(|| {
        let mut wx = x.clone();
        for (i, &wi) in w.iter().enumerate() {
            wx.row_mut(i).scale_mut(wi);
        }
        x.transpose() * wx - a.transpose() * &h_inv_a
    });
    (gradient, schur)
}

/// β of the model without random effects (a logistic regression by IRLS), PIRLS's start.
pub fn glm_start(x: &DMatrix<f64>, counts: &Counts) -> DVector<f64> {
    let n = x.nrows();
    let mut beta = DVector::zeros(x.ncols());
    for _ in 0..50 {
        let eta = x * &beta;
        let mut xtwx = DMatrix::zeros(x.ncols(), x.ncols());
        let mut score = DVector::zeros(x.ncols());
        for i in 0..n {
            let mu = logistic(eta[i]);
            let w = (counts.trials[i] * mu * (1.0 - mu)).max(1e-12);
            let xi = x.row(i).transpose();
            xtwx += &xi * xi.transpose() * w;
            score += xi * (counts.successes[i] - counts.trials[i] * mu);
        }
        let Some(chol) = Cholesky::new(xtwx) else {
            break;
        };
        let step = chol.solve(&score);
        beta += &step;
        if step.amax() < 1e-10 {
            break;
        }
    }
    beta
}
