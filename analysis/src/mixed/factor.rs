//! The random-effects structure and the Cholesky factor L of Λ'Z'WZΛ + I (Bates et al. 2015,
//! §3.2–3.4), exploiting the sparsity lme4 gets from CHOLMOD: the random-effects term with the
//! most grouping levels (participants, or items) comes first and its block of Λ'Z'WZΛ + I is
//! block diagonal (one p × p block per level), so only the Schur complement of the remaining
//! terms is dense. With crossed participants × items that is a matrix of the size of the
//! smaller factor; a term with many levels never costs a dense matrix of its size.
//!
//! The dense pieces use nalgebra's Cholesky and triangular solves.

use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

use super::design::RandomBlock;

/// The layout of u (the spherical random effects): term by term, level by level, column by
/// column within a level (lme4's order).
#[derive(Debug, Clone)]
pub struct Structure {
    /// Per term: (columns p, levels ℓ, offset of its first effect in u).
    pub terms: Vec<(usize, usize, usize)>,
    /// Total number of random effects q.
    pub q: usize,
    /// Per term, per row: the level; row-major per term `values` (n × p).
    level_of_row: Vec<Vec<usize>>,
    values: Vec<DMatrix<f64>>,
    n: usize,
}

impl Structure {
    /// `blocks` in lme4's order; the first must be the term with the most levels.
    pub fn new(blocks: &[RandomBlock]) -> Self {
        let mut terms = Vec::new();
        let mut offset = 0;
        for b in blocks {
            terms.push((b.columns.len(), b.levels.len(), offset));
            offset += b.columns.len() * b.levels.len();
        }
        Self {
            terms,
            q: offset,
            level_of_row: blocks.iter().map(|b| b.level_of_row.clone()).collect(),
            values: blocks.iter().map(|b| b.values.clone()).collect(),
            n: blocks.first().map_or(0, |b| b.level_of_row.len()),
        }
    }

    /// Number of θ entries: the lower triangle of each term's p × p factor.
    pub fn theta_len(&self) -> usize {
        self.terms.iter().map(|(p, _, _)| p * (p + 1) / 2).sum()
    }

    /// θ's start (lme4's): identity factors.
    pub fn theta_start(&self) -> Vec<f64> {
        let mut theta = Vec::new();
        for &(p, _, _) in &self.terms {
            for c in 0..p {
                for r in c..p {
                    theta.push(if r == c { 1.0 } else { 0.0 });
                }
            }
        }
        theta
    }

    /// Each term's lower-triangular factor T from θ (column-major lower triangle, as lme4).
    pub fn factors(&self, theta: &[f64]) -> Vec<DMatrix<f64>> {
        let mut at = 0;
        self.terms
            .iter()
            .map(|&(p, _, _)| {
                let mut t = DMatrix::zeros(p, p);
                for c in 0..p {
                    for r in c..p {
                        t[(r, c)] = theta[at];
                        at += 1;
                    }
                }
                t
            })
            .collect()
    }

    /// ZΛ row by row: for each row, (column in u, value) per term's columns.
    pub fn z_lambda(&self, theta: &[f64]) -> ZLambda {
        let factors = self.factors(theta);
        let width: usize = self.terms.iter().map(|(p, _, _)| p).sum();
        let mut columns = Vec::with_capacity(self.n * width);
        let mut values = Vec::with_capacity(self.n * width);
        for i in 0..self.n {
            for (t, &(p, _, offset)) in self.terms.iter().enumerate() {
                let level = self.level_of_row[t][i];
                let z = &self.values[t];
                let f = &factors[t];
                for c in 0..p {
                    // (z' T)_c = Σ_{r ≥ c} z_r T_rc
                    let mut v = 0.0;
                    for r in c..p {
                        v += z[(i, r)] * f[(r, c)];
                    }
                    columns.push(offset + level * p + c);
                    values.push(v);
                }
            }
        }
        ZLambda {
            width,
            lead: self.terms.first().map_or(0, |t| t.0 * t.1),
            lead_p: self.terms.first().map_or(0, |t| t.0),
            q: self.q,
            columns,
            values,
        }
    }
}

/// ZΛ as a sparse matrix with a fixed number of entries per row.
#[derive(Debug, Clone)]
pub struct ZLambda {
    width: usize,
    /// Effects of the leading (block-diagonal) term.
    lead: usize,
    lead_p: usize,
    q: usize,
    columns: Vec<usize>,
    values: Vec<f64>,
}

impl ZLambda {
    fn row(&self, i: usize) -> (&[usize], &[f64]) {
        let s = i * self.width;
        (
            &self.columns[s..s + self.width],
            &self.values[s..s + self.width],
        )
    }

    pub fn rows(&self) -> usize {
        self.columns.len().checked_div(self.width).unwrap_or(0)
    }

    /// (ZΛ) u, one value per row.
    pub fn times(&self, u: &DVector<f64>) -> DVector<f64> {
        DVector::from_iterator(
            self.rows(),
            (0..self.rows()).map(|i| {
                let (c, v) = self.row(i);
                c.iter().zip(v).map(|(&c, &v)| v * u[c]).sum::<f64>()
            }),
        )
    }

    /// (ZΛ)' r.
    pub fn t_times(&self, r: &[f64]) -> DVector<f64> {
        let mut out = DVector::zeros(self.q);
        for (i, &s) in r.iter().enumerate().take(self.rows()) {
            let (c, v) = self.row(i);
            for (&c, &v) in c.iter().zip(v) {
                out[c] += v * s;
            }
        }
        out
    }

    /// (ZΛ)' diag(w) X.
    pub fn t_times_matrix(&self, w: Option<&[f64]>, x: &DMatrix<f64>) -> DMatrix<f64> {
        let mut out = DMatrix::zeros(self.q, x.ncols());
        for i in 0..self.rows() {
            let (c, v) = self.row(i);
            let s = w.map_or(1.0, |w| w[i]);
            for j in 0..x.ncols() {
                let xij = x[(i, j)] * s;
                if xij != 0.0 {
                    for (&c, &v) in c.iter().zip(v) {
                        out[(c, j)] += v * xij;
                    }
                }
            }
        }
        out
    }

    /// The Cholesky factor of (ZΛ)' diag(w) (ZΛ) + I; `None` if it is not positive definite
    /// (only through non-finite weights: the matrix is ≥ I).
    pub fn factor(&self, w: Option<&[f64]>) -> Option<Factor> {
        let p0 = self.lead_p;
        let levels = self.lead.checked_div(p0).unwrap_or(0);
        let rest = self.q - self.lead;
        // Flat row-major blocks: A_l (p0 × p0), B_l (p0 × rest); C dense.
        let mut la = vec![0.0; levels * p0 * p0];
        for l in 0..levels {
            for r in 0..p0 {
                la[(l * p0 + r) * p0 + r] = 1.0;
            }
        }
        let mut f = vec![0.0; levels * p0 * rest];
        let mut c = DMatrix::identity(rest, rest);
        for i in 0..self.rows() {
            let (cols, vals) = self.row(i);
            let wi = w.map_or(1.0, |w| w[i]);
            let level = cols[0] / p0.max(1);
            for x in 0..self.width {
                let wx = wi * vals[x];
                if wx == 0.0 {
                    continue;
                }
                if x < p0 {
                    let r = cols[x] - level * p0;
                    for y in 0..self.width {
                        if y < p0 {
                            la[(level * p0 + r) * p0 + cols[y] - level * p0] += wx * vals[y];
                        } else {
                            f[(level * p0 + r) * rest + cols[y] - self.lead] += wx * vals[y];
                        }
                    }
                } else {
                    for y in p0..self.width {
                        c[(cols[x] - self.lead, cols[y] - self.lead)] += wx * vals[y];
                    }
                }
            }
        }
        let mut logdet = 0.0;
        let mut s = c;
        for l in 0..levels {
            let block = &mut la[l * p0 * p0..(l + 1) * p0 * p0];
            // Cholesky of the small block in place (lower triangle).
            for j in 0..p0 {
                let mut d = block[j * p0 + j];
                for k in 0..j {
                    d -= block[j * p0 + k] * block[j * p0 + k];
                }
                if d <= 0.0 || !d.is_finite() {
                    return None;
                }
                let d = d.sqrt();
                block[j * p0 + j] = d;
                logdet += 2.0 * d.ln();
                for i in j + 1..p0 {
                    let mut v = block[i * p0 + j];
                    for k in 0..j {
                        v -= block[i * p0 + k] * block[j * p0 + k];
                    }
                    block[i * p0 + j] = v / d;
                }
                for i in 0..j {
                    block[i * p0 + j] = 0.0;
                }
            }
            // F_l = L_A⁻¹ B_l, then S −= F_l' F_l.
            let fl = &mut f[l * p0 * rest..(l + 1) * p0 * rest];
            for r in 0..p0 {
                for k in 0..r {
                    let lrk = block[r * p0 + k];
                    if lrk != 0.0 {
                        for col in 0..rest {
                            fl[r * rest + col] -= lrk * fl[k * rest + col];
                        }
                    }
                }
                let d = block[r * p0 + r];
                for col in 0..rest {
                    fl[r * rest + col] /= d;
                }
            }
        }
        // S = C − F'F in one product (matrixmultiply's kernel): the flat row-major F is F'
        // column-major.
        if rest > 0 && levels > 0 {
            let ft = nalgebra::DMatrixView::from_slice(&f, rest, levels * p0);
            s.gemm(-1.0, &ft, &ft.transpose(), 1.0);
        }
        let ls: Cholesky<f64, Dyn> = Cholesky::new(s)?;
        let ls = ls.unpack();
        logdet += 2.0 * ls.diagonal().iter().map(|d| d.ln()).sum::<f64>();
        Some(Factor {
            p0,
            levels,
            rest,
            la,
            f,
            ls,
            logdet,
        })
    }

    /// ‖L⁻¹ m_i‖² = m_i' (Λ'Z'WZΛ + I)⁻¹ m_i for every row m_i of ZΛ, which the derivative
    /// of log|L|² needs. With v = r − F_l'y_A (y_A = L_A⁻¹ a, a the row's leading entries at
    /// level l, r its other entries) it is ‖y_A‖² + v'S⁻¹v; S⁻¹, F_l S⁻¹ and F_l S⁻¹ F_l' are
    /// formed once, so a row costs its few non-zeros, not a triangular solve of S.
    pub fn leverages(&self, factor: &Factor) -> Vec<f64> {
        let (p0, rest) = (factor.p0, factor.rest);
        let s_inv = if rest > 0 {
            let linv = factor
                .ls
                .solve_lower_triangular(&DMatrix::identity(rest, rest))
                .unwrap_or_else(|| DMatrix::from_element(rest, rest, f64::NAN));
            linv.transpose() * linv
        } else {
            DMatrix::zeros(0, 0)
        };
        // P_l = F_l S⁻¹ (p0 × rest) and Q_l = P_l F_l' (p0 × p0), per level.
        let mut p = vec![0.0; factor.levels * p0 * rest];
        let mut q = vec![0.0; factor.levels * p0 * p0];
        for l in 0..factor.levels {
            let fl = &factor.f[l * p0 * rest..(l + 1) * p0 * rest];
            for r in 0..p0 {
                for j in 0..rest {
                    let mut v = 0.0;
                    for i in 0..rest {
                        v += fl[r * rest + i] * s_inv[(i, j)];
                    }
                    p[(l * p0 + r) * rest + j] = v;
                }
            }
            for r in 0..p0 {
                for t in 0..p0 {
                    let mut v = 0.0;
                    for j in 0..rest {
                        v += p[(l * p0 + r) * rest + j] * fl[t * rest + j];
                    }
                    q[(l * p0 + r) * p0 + t] = v;
                }
            }
        }
        let mut out = Vec::with_capacity(self.rows());
        let mut y = vec![0.0; p0];
        for i in 0..self.rows() {
            let (cols, vals) = self.row(i);
            let l = cols[0] / p0.max(1);
            let block = &factor.la[l * p0 * p0..(l + 1) * p0 * p0];
            for r in 0..p0 {
                let mut v = vals[r];
                for k in 0..r {
                    v -= block[r * p0 + k] * y[k];
                }
                y[r] = v / block[r * p0 + r];
            }
            let mut h: f64 = y.iter().map(|v| v * v).sum();
            let others = cols[p0..].iter().zip(&vals[p0..]);
            for (&ci, &vi) in others.clone() {
                let i = ci - self.lead;
                for (&cj, &vj) in others.clone() {
                    h += vi * vj * s_inv[(i, cj - self.lead)];
                }
                let mut py = 0.0;
                for (r, yr) in y.iter().enumerate() {
                    py += p[(l * p0 + r) * rest + i] * yr;
                }
                h -= 2.0 * vi * py;
            }
            for r in 0..p0 {
                for t in 0..p0 {
                    h += y[r] * q[(l * p0 + r) * p0 + t] * y[t];
                }
            }
            out.push(h);
        }
        out
    }
}

/// L with L L' = Λ'Z'WZΛ + I, as [L_A 0; F' L_S]: L_A block diagonal (one p0 × p0 block per
/// level of the leading term), F = L_A⁻¹B, L_S the Cholesky factor of S = C − F'F.
#[derive(Debug, Clone)]
pub struct Factor {
    p0: usize,
    levels: usize,
    rest: usize,
    /// Per level, row-major p0 × p0 lower-triangular L_A.
    la: Vec<f64>,
    /// Per level, row-major p0 × rest F_l.
    f: Vec<f64>,
    ls: DMatrix<f64>,
    /// log |L|² = log det(Λ'Z'WZΛ + I).
    pub logdet: f64,
}

impl Factor {
    /// L⁻¹ R for a q × k matrix R.
    pub fn forward(&self, r: &DMatrix<f64>) -> DMatrix<f64> {
        let (p0, rest) = (self.p0, self.rest);
        let lead_len = self.levels * p0;
        let k = r.ncols();
        let mut out = r.clone();
        let mut rc = r.rows(lead_len, rest).into_owned();
        let mut y = vec![0.0; p0];
        for l in 0..self.levels {
            let block = &self.la[l * p0 * p0..(l + 1) * p0 * p0];
            let fl = &self.f[l * p0 * rest..(l + 1) * p0 * rest];
            for j in 0..k {
                for t in 0..p0 {
                    let mut v = r[(l * p0 + t, j)];
                    for m in 0..t {
                        v -= block[t * p0 + m] * y[m];
                    }
                    y[t] = v / block[t * p0 + t];
                    out[(l * p0 + t, j)] = y[t];
                }
                for (t, &yt) in y.iter().enumerate() {
                    if yt != 0.0 {
                        for i in 0..rest {
                            rc[(i, j)] -= fl[t * rest + i] * yt;
                        }
                    }
                }
            }
        }
        if rest > 0 {
            self.ls.solve_lower_triangular_mut(&mut rc);
            out.rows_mut(lead_len, rest).copy_from(&rc);
        }
        out
    }

    /// L'⁻¹ Y for a q × k matrix Y.
    pub fn backward(&self, y: &DMatrix<f64>) -> DMatrix<f64> {
        let (p0, rest) = (self.p0, self.rest);
        let lead_len = self.levels * p0;
        let k = y.ncols();
        let mut out = y.clone();
        let mut xc = y.rows(lead_len, rest).into_owned();
        if rest > 0 {
            self.ls.tr_solve_lower_triangular_mut(&mut xc);
            out.rows_mut(lead_len, rest).copy_from(&xc);
        }
        let mut v = vec![0.0; p0];
        for l in 0..self.levels {
            let block = &self.la[l * p0 * p0..(l + 1) * p0 * p0];
            let fl = &self.f[l * p0 * rest..(l + 1) * p0 * rest];
            for j in 0..k {
                for t in 0..p0 {
                    let mut value = y[(l * p0 + t, j)];
                    for i in 0..rest {
                        value -= fl[t * rest + i] * xc[(i, j)];
                    }
                    v[t] = value;
                }
                for t in (0..p0).rev() {
                    let mut value = v[t];
                    for m in t + 1..p0 {
                        value -= block[m * p0 + t] * out[(l * p0 + m, j)];
                    }
                    out[(l * p0 + t, j)] = value / block[t * p0 + t];
                }
            }
        }
        out
    }

    pub fn forward_vector(&self, r: &DVector<f64>) -> DVector<f64> {
        let m = DMatrix::from_column_slice(r.len(), 1, r.as_slice());
        self.forward(&m).column(0).into_owned()
    }

    pub fn backward_vector(&self, y: &DVector<f64>) -> DVector<f64> {
        let m = DMatrix::from_column_slice(y.len(), 1, y.as_slice());
        self.backward(&m).column(0).into_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The block factor equals a dense Cholesky of the same matrix.
    #[test]
    fn block_factor_equals_dense_cholesky() {
        // 6 rows, a leading term with 3 levels × 2 columns and a second with 2 levels × 1.
        let lead = RandomBlock {
            text: "1 + x | g".into(),
            group: "g".into(),
            levels: vec!["a".into(), "b".into(), "c".into()],
            level_of_row: vec![0, 0, 1, 1, 2, 2],
            values: DMatrix::from_row_slice(
                6,
                2,
                &[1.0, 0.5, 1.0, -1.0, 1.0, 2.0, 1.0, 0.1, 1.0, -0.3, 1.0, 1.5],
            ),
            columns: vec!["(Intercept)".into(), "x".into()],
        };
        let second = RandomBlock {
            text: "1 | h".into(),
            group: "h".into(),
            levels: vec!["u".into(), "v".into()],
            level_of_row: vec![0, 1, 0, 1, 1, 0],
            values: DMatrix::from_element(6, 1, 1.0),
            columns: vec!["(Intercept)".into()],
        };
        let s = Structure::new(&[lead, second]);
        let theta = [0.9, 0.3, 0.7, 1.4];
        let zl = s.z_lambda(&theta);
        let w = [0.2, 0.5, 1.0, 0.25, 0.7, 0.1];
        let factor = zl.factor(Some(&w)).expect("positive definite");
        // Dense Λ'Z'WZΛ + I.
        let mut dense = DMatrix::<f64>::identity(s.q, s.q);
        let mut m = DMatrix::<f64>::zeros(6, s.q);
        for i in 0..6 {
            let (c, v) = zl.row(i);
            for (&c, &v) in c.iter().zip(v) {
                m[(i, c)] = v;
            }
        }
        dense += m.transpose() * DMatrix::from_diagonal(&DVector::from_row_slice(&w)) * &m;
        let chol = Cholesky::new(dense.clone()).expect("pd");
        let expected_logdet = 2.0 * chol.l().diagonal().iter().map(|d| d.ln()).sum::<f64>();
        assert!((factor.logdet - expected_logdet).abs() < 1e-12);
        let r = DMatrix::from_fn(s.q, 2, |i, j| (i as f64 + 1.0) * (j as f64 - 0.5));
        let x = factor.backward(&factor.forward(&r));
        let back = &dense * &x;
        assert!((back - r).abs().max() < 1e-12);
        let inverse = dense.try_inverse().expect("invertible");
        let leverages = zl.leverages(&factor);
        for (i, leverage) in leverages.iter().enumerate() {
            let row = m.row(i);
            let expected = (row * &inverse * row.transpose())[(0, 0)];
            assert!((leverage - expected).abs() < 1e-12, "row {i}");
        }
    }
}
