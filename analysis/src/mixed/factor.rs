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

    /// (ZΛ)' diag(w) r.
    pub fn t_times(&self, w: Option<&[f64]>, r: &[f64]) -> DVector<f64> {
        let mut out = DVector::zeros(self.q);
        for i in 0..self.rows() {
            let (c, v) = self.row(i);
            let s = w.map_or(1.0, |w| w[i]) * r[i];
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
        let mut a: Vec<DMatrix<f64>> = (0..levels).map(|_| DMatrix::identity(p0, p0)).collect();
        let mut b: Vec<DMatrix<f64>> = (0..levels).map(|_| DMatrix::zeros(p0, rest)).collect();
        let mut c = DMatrix::identity(rest, rest);
        for i in 0..self.rows() {
            let (cols, vals) = self.row(i);
            let wi = w.map_or(1.0, |w| w[i]);
            // The first p0 entries of a row belong to the leading term.
            let level = cols[0] / p0.max(1);
            for x in 0..self.width {
                for y in 0..self.width {
                    let value = wi * vals[x] * vals[y];
                    match (x < p0, y < p0) {
                        (true, true) => {
                            a[level][(cols[x] - level * p0, cols[y] - level * p0)] += value;
                        }
                        (true, false) => {
                            b[level][(cols[x] - level * p0, cols[y] - self.lead)] += value;
                        }
                        (false, false) => {
                            c[(cols[x] - self.lead, cols[y] - self.lead)] += value;
                        }
                        (false, true) => {}
                    }
                }
            }
        }
        let mut lead = Vec::with_capacity(levels);
        let mut f = Vec::with_capacity(levels);
        let mut logdet = 0.0;
        let mut s = c;
        for (a, b) in a.into_iter().zip(b) {
            let l = Cholesky::new(a)?.unpack();
            logdet += 2.0 * l.diagonal().iter().map(|d| d.ln()).sum::<f64>();
            let fl = l.solve_lower_triangular(&b)?;
            s -= fl.transpose() * &fl;
            lead.push(l);
            f.push(fl);
        }
        let ls: Cholesky<f64, Dyn> = Cholesky::new(s)?;
        let ls = ls.unpack();
        logdet += 2.0 * ls.diagonal().iter().map(|d| d.ln()).sum::<f64>();
        Some(Factor {
            p0,
            lead,
            f,
            ls,
            logdet,
        })
    }
}

/// L with L L' = Λ'Z'WZΛ + I, as [L_A 0; F' L_S].
#[derive(Debug, Clone)]
pub struct Factor {
    p0: usize,
    lead: Vec<DMatrix<f64>>,
    f: Vec<DMatrix<f64>>,
    ls: DMatrix<f64>,
    /// log |L|² = log det(Λ'Z'WZΛ + I).
    pub logdet: f64,
}

impl Factor {
    /// L⁻¹ R for a q × k matrix R.
    pub fn forward(&self, r: &DMatrix<f64>) -> DMatrix<f64> {
        let p0 = self.p0;
        let lead_len = self.lead.len() * p0;
        let mut out = r.clone();
        let mut rest = r.rows(lead_len, r.nrows() - lead_len).into_owned();
        for (l, (la, fl)) in self.lead.iter().zip(&self.f).enumerate() {
            let block = r.rows(l * p0, p0).into_owned();
            let y = la
                .solve_lower_triangular(&block)
                .unwrap_or_else(|| block.clone());
            rest -= fl.transpose() * &y;
            out.rows_mut(l * p0, p0).copy_from(&y);
        }
        let yc = self.ls.solve_lower_triangular(&rest).unwrap_or(rest);
        out.rows_mut(lead_len, out.nrows() - lead_len)
            .copy_from(&yc);
        out
    }

    /// L'⁻¹ Y for a q × k matrix Y.
    pub fn backward(&self, y: &DMatrix<f64>) -> DMatrix<f64> {
        let p0 = self.p0;
        let lead_len = self.lead.len() * p0;
        let mut out = y.clone();
        let yc = y.rows(lead_len, y.nrows() - lead_len).into_owned();
        let xc = self.ls.tr_solve_lower_triangular(&yc).unwrap_or(yc);
        for (l, (la, fl)) in self.lead.iter().zip(&self.f).enumerate() {
            let block = y.rows(l * p0, p0).into_owned() - fl * &xc;
            let x = la
                .tr_solve_lower_triangular(&block)
                .unwrap_or_else(|| block.clone());
            out.rows_mut(l * p0, p0).copy_from(&x);
        }
        out.rows_mut(lead_len, out.nrows() - lead_len)
            .copy_from(&xc);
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
    }
}
