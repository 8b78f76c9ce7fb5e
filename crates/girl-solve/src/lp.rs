//! A small dense two-phase simplex method with Bland's rule, for the linear programs of
//! docs/method.md §5 (`x ∈ {1, ∞}`) and §8 (`MaxExpertValue`). Sizes here are tens of rows and
//! columns, so a tableau is the simplest exact method; Bland's rule rules out cycling on the
//! highly degenerate programs (`Dω ± t` rows with zero right-hand side).

/// How an LP solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LpStatus {
    Optimal,
    Infeasible,
    Unbounded,
    IterationLimit,
}

#[derive(Debug, Clone)]
pub(crate) struct LpSolution {
    pub status: LpStatus,
    /// Primal solution (meaningful when `status == Optimal`).
    pub x: Vec<f64>,
    /// `cᵀx`.
    pub objective: f64,
    /// Simplex pivots over both phases.
    pub iterations: usize,
    /// Phase-1 optimum: the sum of artificial variables (0 when feasible), on the row-scaled
    /// program.
    pub infeasibility: f64,
}

struct Tableau {
    t: Vec<Vec<f64>>, // (m + 1) rows; last row = reduced costs, last column = rhs
    basis: Vec<usize>,
    m: usize,
    ncols: usize, // columns excluding rhs
}

impl Tableau {
    fn pivot(&mut self, p: usize, q: usize) {
        let rhs = self.ncols;
        let piv = self.t[p][q];
        for j in 0..=rhs {
            self.t[p][j] /= piv;
        }
        self.t[p][q] = 1.0;
        let prow = self.t[p].clone();
        for i in 0..=self.m {
            if i == p {
                continue;
            }
            let f = self.t[i][q];
            if f != 0.0 {
                for j in 0..=rhs {
                    self.t[i][j] -= f * prow[j];
                }
                self.t[i][q] = 0.0;
            }
        }
        self.basis[p] = q;
    }

    /// Runs Bland's rule on columns `0..allowed`. Returns `Ok(())` at optimality,
    /// `Err(status)` otherwise.
    fn run(&mut self, allowed: usize, iters: &mut usize, max_iter: usize) -> Result<(), LpStatus> {
        let rhs = self.ncols;
        let cmax = (0..allowed)
            .map(|j| self.t[self.m][j].abs())
            .fold(1.0f64, f64::max);
        let tol_rc = 1e-11 * cmax;
        let tol_piv = 1e-11;
        loop {
            let Some(q) = (0..allowed).find(|&j| self.t[self.m][j] < -tol_rc) else {
                return Ok(());
            };
            let mut best: Option<(usize, f64)> = None;
            for i in 0..self.m {
                let a = self.t[i][q];
                if a > tol_piv {
                    let ratio = self.t[i][rhs].max(0.0) / a;
                    best = match best {
                        None => Some((i, ratio)),
                        Some((bi, br)) => {
                            let tie = (ratio - br).abs() <= 1e-12 * br.abs().max(1e-300);
                            if (ratio < br && !tie) || (tie && self.basis[i] < self.basis[bi]) {
                                Some((i, ratio))
                            } else {
                                Some((bi, br))
                            }
                        }
                    };
                }
            }
            let Some((p, _)) = best else {
                return Err(LpStatus::Unbounded);
            };
            self.pivot(p, q);
            *iters += 1;
            if *iters >= max_iter {
                return Err(LpStatus::IterationLimit);
            }
        }
    }
}

/// Solves `min cᵀx s.t. A x = b, x ≥ 0` (`a`: `m` rows of length `n`). Rows are scaled to unit
/// max-norm first; the primal solution is refined by re-solving `B x_B = b` on the final basis.
/// `feas_tol`: the program is infeasible when the phase-1 optimum exceeds it.
pub(crate) fn solve_standard(a: &[Vec<f64>], b: &[f64], c: &[f64], feas_tol: f64) -> LpSolution {
    let m = a.len();
    let n = c.len();
    // Row scaling and sign fix (b ≥ 0).
    let mut rows: Vec<Vec<f64>> = Vec::with_capacity(m);
    let mut rhs: Vec<f64> = Vec::with_capacity(m);
    for i in 0..m {
        let s = a[i].iter().fold(b[i].abs(), |acc, v| acc.max(v.abs()));
        let s = if s > 0.0 { s } else { 1.0 };
        let sign = if b[i] < 0.0 { -1.0 } else { 1.0 };
        rows.push(a[i].iter().map(|v| sign * v / s).collect());
        rhs.push(sign * b[i] / s);
    }
    let ncols = n + m;
    let mut t = vec![vec![0.0; ncols + 1]; m + 1];
    for i in 0..m {
        t[i][..n].copy_from_slice(&rows[i]);
        t[i][n + i] = 1.0;
        t[i][ncols] = rhs[i];
    }
    // Phase-1 reduced costs: cost 1 on artificials, basis = artificials.
    for j in 0..n {
        t[m][j] = -(0..m).map(|i| rows[i][j]).sum::<f64>();
    }
    t[m][ncols] = -rhs.iter().sum::<f64>();
    let mut tab = Tableau {
        t,
        basis: (n..n + m).collect(),
        m,
        ncols,
    };
    let max_iter = 50 * (m + n) + 1000;
    let mut iters = 0;
    let fail = |status, iters| LpSolution {
        status,
        x: vec![0.0; n],
        objective: f64::NAN,
        iterations: iters,
        infeasibility: f64::NAN,
    };
    if let Err(s) = tab.run(ncols, &mut iters, max_iter) {
        // Phase 1 is bounded below by 0; only the iteration limit can stop it.
        return fail(s, iters);
    }
    let infeasibility = -tab.t[m][ncols];
    if infeasibility > feas_tol {
        let mut out = fail(LpStatus::Infeasible, iters);
        out.infeasibility = infeasibility;
        return out;
    }
    // Drive artificials out of the basis where possible.
    for i in 0..m {
        if tab.basis[i] >= n
            && let Some(j) = (0..n).find(|&j| tab.t[i][j].abs() > 1e-9)
        {
            tab.pivot(i, j);
            iters += 1;
        }
    }
    // Phase 2 reduced costs.
    for j in 0..=ncols {
        let cj = if j < n { c[j] } else { 0.0 };
        let zj: f64 = (0..m)
            .map(|i| {
                let bi = tab.basis[i];
                let cb = if bi < n { c[bi] } else { 0.0 };
                cb * tab.t[i][j]
            })
            .sum();
        tab.t[m][j] = if j == ncols { -zj } else { cj - zj };
    }
    if let Err(s) = tab.run(n, &mut iters, max_iter) {
        return fail(s, iters);
    }
    let mut x = vec![0.0; n];
    for i in 0..m {
        if tab.basis[i] < n {
            x[tab.basis[i]] = tab.t[i][ncols].max(0.0);
        }
    }
    // Refinement on the final basis, when it is made of original columns only.
    if tab.basis.iter().all(|&bi| bi < n)
        && let Some(xb) = solve_dense(
            &(0..m)
                .map(|i| tab.basis.iter().map(|&bj| rows[i][bj]).collect())
                .collect::<Vec<Vec<f64>>>(),
            &rhs,
        )
        && xb.iter().all(|v| *v >= -1e-9)
    {
        x = vec![0.0; n];
        for (k, &bj) in tab.basis.iter().enumerate() {
            x[bj] = xb[k].max(0.0);
        }
    }
    let objective = c.iter().zip(&x).map(|(a, b)| a * b).sum();
    LpSolution {
        status: LpStatus::Optimal,
        x,
        objective,
        iterations: iters,
        infeasibility,
    }
}

/// Gaussian elimination with partial pivoting; `None` when singular.
fn solve_dense(a: &[Vec<f64>], b: &[f64]) -> Option<Vec<f64>> {
    let n = b.len();
    let mut m: Vec<Vec<f64>> = a.to_vec();
    let mut x = b.to_vec();
    let scale = m
        .iter()
        .flat_map(|r| r.iter())
        .fold(0.0f64, |s, v| s.max(v.abs()));
    for col in 0..n {
        let p = (col..n).max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))?;
        if m[p][col].abs() <= 1e-13 * scale {
            return None;
        }
        m.swap(p, col);
        x.swap(p, col);
        for i in col + 1..n {
            let f = m[i][col] / m[col][col];
            if f != 0.0 {
                for j in col..n {
                    m[i][j] -= f * m[col][j];
                }
                x[i] -= f * x[col];
            }
        }
    }
    for col in (0..n).rev() {
        let s: f64 = (col + 1..n).map(|j| m[col][j] * x[j]).sum();
        x[col] = (x[col] - s) / m[col][col];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_lp_optimum() {
        // min −x − y s.t. x + 2y + s1 = 4, 3x + y + s2 = 6 → x = 1.6, y = 1.2.
        let a = vec![vec![1.0, 2.0, 1.0, 0.0], vec![3.0, 1.0, 0.0, 1.0]];
        let sol = solve_standard(&a, &[4.0, 6.0], &[-1.0, -1.0, 0.0, 0.0], 1e-9);
        assert_eq!(sol.status, LpStatus::Optimal);
        assert!((sol.x[0] - 1.6).abs() < 1e-14 && (sol.x[1] - 1.2).abs() < 1e-14);
        assert!((sol.objective + 2.8).abs() < 1e-14);
    }

    #[test]
    fn infeasible_and_unbounded() {
        // x1 + x2 = 1 and x1 + x2 = 2.
        let a = vec![vec![1.0, 1.0], vec![1.0, 1.0]];
        let sol = solve_standard(&a, &[1.0, 2.0], &[0.0, 0.0], 1e-9);
        assert_eq!(sol.status, LpStatus::Infeasible);
        // min −x1 s.t. x1 − x2 = 0.
        let a = vec![vec![1.0, -1.0]];
        let sol = solve_standard(&a, &[0.0], &[-1.0, 0.0], 1e-9);
        assert_eq!(sol.status, LpStatus::Unbounded);
    }

    #[test]
    fn redundant_rows_are_tolerated() {
        // x1 + x2 = 1 twice; min x1 → (0, 1).
        let a = vec![vec![1.0, 1.0], vec![2.0, 2.0]];
        let sol = solve_standard(&a, &[1.0, 2.0], &[1.0, 0.0], 1e-9);
        assert_eq!(sol.status, LpStatus::Optimal);
        assert!(sol.x[0].abs() < 1e-14 && (sol.x[1] - 1.0).abs() < 1e-14);
    }
}
