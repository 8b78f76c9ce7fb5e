//! Maximum-likelihood fitting of a [`GaussianPolicy`] to demonstrations: closed-form
//! (generalized, weighted, optionally ridge-penalized) least squares.
//!
//! Paper, section "Approximated Expert's Policy Parameters": `θ̂ = argmax_θ Π_t π_θ(a_t|s_t)`;
//! docs/method.md §7.4 fits `N(θᵀψ(s), 2)` with fixed variance 2 for three bases.
//!
//! # Derivation
//!
//! Every mean model is `μ_θ(s) = X(s) θ` (see [`MeanModel`]). With a fixed covariance `Σ` and
//! per-step weights `w_t ≥ 0`, the weighted negative log-likelihood is, up to a constant,
//!
//! `ℓ(θ) = ½ Σ_t w_t (a_t − X_t θ)ᵀ Σ⁻¹ (a_t − X_t θ)`,
//!
//! a quadratic in θ minimized by the generalized-least-squares normal equations
//! `(Σ_t w_t X_tᵀ Σ⁻¹ X_t) θ = Σ_t w_t X_tᵀ Σ⁻¹ a_t`.
//!
//! - [`MeanModel::Linear`] and [`MeanModel::Features`]: `X_t = I_m ⊗ ψ_tᵀ` shares the regressors
//!   `ψ_t` (`= s_t` for Linear) across action components, so with `G = Σ_t w_t ψ_t ψ_tᵀ` and
//!   `B = Σ_t w_t ψ_t a_tᵀ` the equations read `(Σ⁻¹ ⊗ G) θ = (Σ⁻¹ ⊗ I) vec(B)`; multiplying by
//!   `Σ ⊗ I` leaves `G θ_j = B_{·j}`: **ordinary least squares per action component, whatever
//!   Σ** (the seemingly-unrelated-regressions identity). θ̂ does not depend on the fixed
//!   covariance at all, isotropic or not.
//! - [`MeanModel::Diagonal`]: `X_t = diag(s_t)`, so the matrix is `Σ⁻¹ ∘ G` (Hadamard) and the
//!   right-hand side `[Σ⁻¹ ∘ B]·1`: a genuine GLS coupling the components when Σ is not
//!   diagonal; with a diagonal Σ it is again per-component OLS, `θ_p = Σ_t w s_p a_p / Σ_t w s_p²`.
//!
//! # Numerics
//!
//! One Householder QR (faer) of the weighted data `[√w_t ψ_tᵀ | √w_t a_tᵀ]` (`T × (q + m)`) gives
//! `[R C]` with `G = RᵀR` and `B = RᵀC`; everything after works on these `q × q` blocks, never on
//! squared condition numbers: Linear/Features solve `R θ_j = C_{·j}`; Diagonal solves the
//! `m² × m` least-squares problem `X θ ≈ z` with `X_{(i,r),p} = U_{ip} R_{rp}`,
//! `z_{(i,r)} = Σ_j U_{ij} C_{rj}` and `U = L⁻¹`, `Σ = L Lᵀ`, whose normal equations are the ones
//! above. The numerical rank of the design is the number of singular values of `R` (or `X`)
//! above `ε · max(T, d) · σ_max` (ε the f64 machine epsilon).
//!
//! The data are read once. The residual cross-products `S = Σ_t w_t r_t r_tᵀ`,
//! `r_t = a_t − μ_θ(s_t)`, follow from the full triangular factor `F` of `Z` (`ZᵀZ = FᵀF`):
//! `r_t = Z_t B` with `B = [−Θ; I_m]` (`Θ` the `q × m` coefficients: `θ_{j·q+l}` at `(l, j)`,
//! or `diag(θ)` for Diagonal), so `S = (F B)ᵀ(F B)`; the residual covariance is `S / Σ_t w_t` and
//! the log-likelihood `−½ tr(Σ⁻¹ S) − ½ (Σ_t w_t) log det(2πΣ)`.
//!
//! # Ridge
//!
//! An optional ridge `λ ≥ 0` adds `(λ/2) θᵀ Ω θ` to `ℓ`, with the penalty in the units of the
//! residual so that it, too, leaves θ̂ independent of the fixed covariance where the unpenalized
//! fit is: `Ω = Σ⁻¹ ⊗ I_q` for Linear/Features (so `θ_j = (G + λI)⁻¹ B_{·j}`: with `Σ = σ² I`
//! this minimizes `Σ_t w_t ‖a_t − X_t θ‖² + λ‖θ‖²`), and `Ω = diag((Σ⁻¹)_{pp})` for Diagonal.

use faer::linalg::solvers::{DenseSolveCore, SolveLstsq};
use faer::{Mat, MatRef, Side};
use girl_mdp::Dataset;

use crate::{DifferentiablePolicy, GaussianPolicy, MeanModel, PolicyError, Result};

/// How a Gaussian MLE obtains the covariance Σ.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum CovarianceFit {
    /// A fixed covariance (`m × m`, row-major, symmetric positive definite): only θ is fitted.
    /// docs/method.md §7.4 uses `Σ = 2` in one dimension.
    Fixed(Vec<f64>),
    /// The joint MLE of θ and a full Σ: `Σ̂ = Σ_t w_t r_t r_tᵀ / Σ_t w_t`, `r_t = a_t − μ_θ̂(s_t)`
    /// (no degrees-of-freedom correction).
    Full,
    /// The joint MLE with a diagonal Σ: `Σ̂_jj = Σ_t w_t r_tj² / Σ_t w_t`.
    Diagonal,
    /// The joint MLE with `Σ = σ² I`: `σ̂² = Σ_t w_t ‖r_t‖² / (m Σ_t w_t)`.
    Isotropic,
}

impl CovarianceFit {
    /// A fixed isotropic covariance `variance · I_m`.
    pub fn fixed_isotropic(action_dim: usize, variance: f64) -> Self {
        let mut cov = vec![0.0; action_dim * action_dim];
        for j in 0..action_dim {
            cov[j * action_dim + j] = variance;
        }
        CovarianceFit::Fixed(cov)
    }
}

/// Settings of a Gaussian maximum-likelihood fit (see the module documentation for the formulas).
///
/// ```
/// use girl_policy::{CovarianceFit, GaussianMle, GaussianRbfBasis, MeanModel};
/// // docs/method.md §7.4 (c): 5 RBFs, fixed variance 2.
/// let mle = GaussianMle::new(
///     MeanModel::features(GaussianRbfBasis::paper_rbf_1d()),
///     CovarianceFit::fixed_isotropic(1, 2.0),
/// );
/// assert_eq!(mle.ridge(), 0.0);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianMle {
    mean: MeanModel,
    covariance: CovarianceFit,
    ridge: f64,
    max_covariance_iterations: usize,
    covariance_tolerance: f64,
    size_limit: girl_mdp::SizeLimit,
}

/// The result of a [`GaussianMle`] fit.
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianFit {
    /// The fitted policy `N(X(s) θ̂, Σ̂)`.
    pub policy: GaussianPolicy,
    /// `Σ_t w_t log π_θ̂(a_t|s_t)` (the plain log-likelihood for unit weights), unpenalized.
    pub log_likelihood: f64,
    /// Numerical rank of the design (at most `d`; `< d` is only possible with a ridge).
    pub rank: usize,
    /// Inverse Hessian of the penalized weighted negative log-likelihood in θ at θ̂ (`d × d`,
    /// row-major) for the final Σ. For unit weights and no ridge this is the inverse observed
    /// Fisher information, the asymptotic covariance of θ̂: `Σ ⊗ G⁻¹` for Linear/Features,
    /// `(Σ⁻¹ ∘ G)⁻¹` for Diagonal.
    pub parameter_covariance: Vec<f64>,
    /// Number of θ solves: 1 whenever θ̂ does not depend on Σ (every case except
    /// [`MeanModel::Diagonal`] with [`CovarianceFit::Full`], which alternates GLS and residual
    /// covariance until θ is stable).
    pub iterations: usize,
    /// Whether the alternation converged (always true when `iterations == 1`).
    pub converged: bool,
}

/// The triangular factor of the weighted data `Z = [√w ψ | √w a]`, plus sizes.
struct Reduced {
    /// `(q + m) × (q + m)` upper triangular, `ZᵀZ = FᵀF`.
    full: Mat<f64>,
    /// `q × q` upper triangular block `R`.
    r: Mat<f64>,
    /// `q × m` block `C`.
    c: Mat<f64>,
    steps: usize,
    /// `Σ_t w_t`.
    weight_sum: f64,
}

impl GaussianMle {
    /// An MLE of `mean`'s θ with covariance `covariance`, no ridge, at most 100 alternations of
    /// θ and Σ (only used by Diagonal with a full Σ) with relative tolerance `1e-12`.
    pub fn new(mean: MeanModel, covariance: CovarianceFit) -> Self {
        Self {
            mean,
            covariance,
            ridge: 0.0,
            max_covariance_iterations: 100,
            covariance_tolerance: 1e-12,
            size_limit: girl_mdp::SizeLimit::default(),
        }
    }

    /// Sets the memory limit for the fit's matrices (the `max(T, q + m) × (q + m)` design and
    /// the `d × d` parameter covariance), checked before they are allocated
    /// ([`PolicyError::Mdp`] wrapping [`girl_mdp::MdpError::TooLarge`]).
    pub fn with_size_limit(mut self, limit: girl_mdp::SizeLimit) -> Self {
        self.size_limit = limit;
        self
    }

    /// Sets the ridge `λ ≥ 0` (see the module documentation for the penalty's exact form).
    pub fn with_ridge(mut self, ridge: f64) -> Self {
        self.ridge = ridge;
        self
    }

    /// Sets the maximum number of θ/Σ alternations and their relative stopping tolerance on θ.
    pub fn with_covariance_iterations(mut self, max_iterations: usize, tolerance: f64) -> Self {
        self.max_covariance_iterations = max_iterations;
        self.covariance_tolerance = tolerance;
        self
    }

    /// The ridge `λ`.
    pub fn ridge(&self) -> f64 {
        self.ridge
    }

    /// The mean model.
    pub fn mean_model(&self) -> &MeanModel {
        &self.mean
    }

    /// The covariance option.
    pub fn covariance(&self) -> &CovarianceFit {
        &self.covariance
    }

    /// Fits θ (and Σ unless fixed) to every step of `data`, with unit weights.
    ///
    /// Errors: dimension mismatch ([`PolicyError::DatasetShape`]), a rank-deficient design
    /// without ridge ([`PolicyError::RankDeficient`], naming the rank and `d`), an invalid fixed
    /// or fitted covariance, or invalid parameters.
    pub fn fit(&self, data: &Dataset) -> Result<GaussianFit> {
        self.fit_impl(data, None)
    }

    /// [`fit`](Self::fit) with one weight `w_t ≥ 0` per step (`data.total_steps()` finite values,
    /// not all zero): integer weights are equivalent to repeating steps.
    pub fn fit_weighted(&self, data: &Dataset, weights: &[f64]) -> Result<GaussianFit> {
        crate::error::check_step_weights(data, weights)?;
        self.fit_impl(data, Some(weights))
    }

    fn check(&self, data: &Dataset) -> Result<()> {
        if !(self.ridge.is_finite() && self.ridge >= 0.0) {
            return Err(PolicyError::InvalidParameter(
                girl_mdp::InvalidParameter::new(
                    "ridge",
                    self.ridge,
                    "must be finite and non-negative",
                ),
            ));
        }
        if !(self.covariance_tolerance.is_finite() && self.covariance_tolerance > 0.0) {
            return Err(PolicyError::InvalidParameter(
                girl_mdp::InvalidParameter::new(
                    "covariance_tolerance",
                    self.covariance_tolerance,
                    "must be finite and positive",
                ),
            ));
        }
        if self.max_covariance_iterations == 0 {
            return Err(PolicyError::InvalidParameter(
                girl_mdp::InvalidParameter::new(
                    "max_covariance_iterations",
                    0,
                    "must be at least 1",
                ),
            ));
        }
        // Sizes first (overflow-checked): a basis of huge degree must fail here with a typed
        // error, not abort in an allocation.
        let m = self.mean.action_dim();
        let (q, d) = (self.shared_dim(), self.mean.n_params());
        let rows = data.total_steps().max(q.saturating_add(m));
        let design = self.size_limit.check(
            || {
                format!(
                    "the Gaussian MLE design matrix ({rows} x {} values)",
                    q.saturating_add(m)
                )
            },
            &[rows, q.saturating_add(m)],
            8,
        );
        let covariance = self.size_limit.check(
            || format!("the Gaussian MLE parameter covariance ({d} x {d} values)"),
            &[d, d],
            8,
        );
        design
            .and(covariance)
            .map_err(|e| PolicyError::Mdp(e.into()))?;
        // Validates the mean model's dimensions (and a fixed covariance) once.
        let probe_cov = match &self.covariance {
            CovarianceFit::Fixed(c) => c.clone(),
            _ => CovarianceFit::fixed_isotropic(m, 1.0).into_fixed(),
        };
        GaussianPolicy::new(
            self.mean.clone(),
            vec![0.0; self.mean.n_params()],
            probe_cov,
        )?;
        for (what, expected, found) in [
            ("state dimension", self.mean.state_dim(), data.state_dim()),
            ("action dimension", m, data.action_dim()),
        ] {
            if expected != found {
                return Err(PolicyError::DatasetShape {
                    what,
                    expected,
                    found,
                });
            }
        }
        Ok(())
    }

    fn fit_impl(&self, data: &Dataset, weights: Option<&[f64]>) -> Result<GaussianFit> {
        self.check(data)?;
        let reduced = self.reduce(data, weights);
        let m = self.mean.action_dim();
        let depends_on_sigma = matches!(self.mean, MeanModel::Diagonal { .. })
            && matches!(self.covariance, CovarianceFit::Full);
        let mut sigma = match &self.covariance {
            CovarianceFit::Fixed(c) => c.clone(),
            _ => CovarianceFit::fixed_isotropic(m, 1.0).into_fixed(),
        };
        let fixed = matches!(self.covariance, CovarianceFit::Fixed(_));
        let mut iterations = 0;
        let mut converged = true;
        let mut previous: Option<Vec<f64>> = None;
        let (theta, rank) = loop {
            iterations += 1;
            let (theta, rank) = self.solve(&reduced, &sigma)?;
            if !fixed {
                sigma = self.residual_covariance(&reduced, &theta);
            }
            if !depends_on_sigma {
                break (theta, rank);
            }
            if let Some(prev) = &previous {
                let scale = theta.iter().fold(1.0f64, |a, t| a.max(t.abs()));
                let change = theta
                    .iter()
                    .zip(prev)
                    .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
                if change <= self.covariance_tolerance * scale {
                    break (theta, rank);
                }
            }
            if iterations >= self.max_covariance_iterations {
                converged = false;
                break (theta, rank);
            }
            previous = Some(theta);
        };
        let policy = GaussianPolicy::new(self.mean.clone(), theta, sigma)?;
        let parameter_covariance = self.parameter_covariance(&reduced, &policy)?;
        let s = self.residual_cross_products(&reduced, policy.params());
        let precision = policy.precision();
        let quad: f64 = precision.iter().zip(&s).map(|(p, v)| p * v).sum();
        let log_likelihood = reduced.weight_sum * policy.log_normalizer() - 0.5 * quad;
        Ok(GaussianFit {
            policy,
            log_likelihood,
            rank,
            parameter_covariance,
            iterations,
            converged,
        })
    }

    /// Number of shared regressor columns `q`: the states for Diagonal and Linear, `ψ` for
    /// Features.
    fn shared_dim(&self) -> usize {
        match &self.mean {
            MeanModel::Features { basis, .. } => crate::StateBasis::dim(basis),
            other => other.state_dim(),
        }
    }

    /// QR of `[√w ψ | √w a]`, keeping `[R C]`.
    fn reduce(&self, data: &Dataset, weights: Option<&[f64]>) -> Reduced {
        let (q, m) = (self.shared_dim(), self.mean.action_dim());
        let (n, steps) = (data.state_dim(), data.total_steps());
        // Zero rows pad short datasets to a square matrix: they change neither ZᵀZ nor the fit.
        let rows = steps.max(q + m);
        let mut z = Mat::<f64>::zeros(rows, q + m);
        let mut psi = vec![0.0; q];
        for t in 0..steps {
            let state = &data.states()[t * n..(t + 1) * n];
            let action = &data.actions()[t * m..(t + 1) * m];
            let sw = weights.map_or(1.0, |w| w[t].sqrt());
            match &self.mean {
                MeanModel::Features { basis, .. } => {
                    crate::StateBasis::evaluate(basis, state, &mut psi)
                }
                _ => psi.copy_from_slice(state),
            }
            for l in 0..q {
                z[(t, l)] = sw * psi[l];
            }
            for j in 0..m {
                z[(t, q + j)] = sw * action[j];
            }
        }
        let qr = z.qr();
        let thin = qr.thin_R();
        let full = Mat::from_fn(q + m, q + m, |i, j| if j >= i { thin[(i, j)] } else { 0.0 });
        let r = Mat::from_fn(q, q, |i, j| full[(i, j)]);
        let c = Mat::from_fn(q, m, |i, j| full[(i, q + j)]);
        let weight_sum = weights.map_or(steps as f64, |w| w.iter().sum());
        Reduced {
            full,
            r,
            c,
            steps,
            weight_sum,
        }
    }

    /// θ̂ for covariance `sigma` and the numerical rank of the design.
    fn solve(&self, reduced: &Reduced, sigma: &[f64]) -> Result<(Vec<f64>, usize)> {
        let (q, m, d) = (
            self.shared_dim(),
            self.mean.action_dim(),
            self.mean.n_params(),
        );
        let tol_rows = reduced.steps.max(d);
        let lambda = self.ridge;
        match &self.mean {
            MeanModel::Diagonal { .. } => {
                let sigma_mat = Mat::from_fn(m, m, |i, j| sigma[i * m + j]);
                let llt = sigma_mat.llt(Side::Lower).map_err(|_| {
                    PolicyError::CovarianceNotPositiveDefinite(
                        "its Cholesky factorization failed".into(),
                    )
                })?;
                // U = L⁻¹ (lower triangular), Σ⁻¹ = UᵀU.
                let u = lower_inverse(llt.L());
                let rows = m * q;
                let x = Mat::from_fn(rows, m, |row, p| {
                    let (i, r) = (row / q, row % q);
                    u[(i, p)] * reduced.r[(r, p)]
                });
                let rank = numerical_rank(x.as_ref(), tol_rows)?;
                if rank < d && lambda == 0.0 {
                    return Err(PolicyError::RankDeficient { rank, n_params: d });
                }
                let zvec = Mat::from_fn(rows, 1, |row, _| {
                    let (i, r) = (row / q, row % q);
                    (0..m).map(|j| u[(i, j)] * reduced.c[(r, j)]).sum()
                });
                let (aug, rhs) =
                    if lambda > 0.0 {
                        let precision = llt.inverse();
                        let aug = Mat::from_fn(rows + m, m, |row, p| {
                            if row < rows {
                                x[(row, p)]
                            } else if row - rows == p {
                                (lambda * precision[(p, p)]).sqrt()
                            } else {
                                0.0
                            }
                        });
                        let rhs = Mat::from_fn(rows + m, 1, |row, _| {
                            if row < rows { zvec[(row, 0)] } else { 0.0 }
                        });
                        (aug, rhs)
                    } else {
                        (x, zvec)
                    };
                let sol = aug.qr().solve_lstsq(&rhs);
                Ok(((0..m).map(|p| sol[(p, 0)]).collect(), rank))
            }
            _ => {
                let rank_r = numerical_rank(reduced.r.as_ref(), tol_rows)?;
                let rank = rank_r * m;
                if rank < d && lambda == 0.0 {
                    return Err(PolicyError::RankDeficient { rank, n_params: d });
                }
                let (aug, rhs) = if lambda > 0.0 {
                    let sl = lambda.sqrt();
                    let aug = Mat::from_fn(2 * q, q, |i, j| {
                        if i < q {
                            reduced.r[(i, j)]
                        } else if i - q == j {
                            sl
                        } else {
                            0.0
                        }
                    });
                    let rhs =
                        Mat::from_fn(2 * q, m, |i, j| if i < q { reduced.c[(i, j)] } else { 0.0 });
                    (aug, rhs)
                } else {
                    (reduced.r.clone(), reduced.c.clone())
                };
                let sol = aug.qr().solve_lstsq(&rhs);
                let mut theta = vec![0.0; d];
                for j in 0..m {
                    for l in 0..q {
                        theta[j * q + l] = sol[(l, j)];
                    }
                }
                Ok((theta, rank))
            }
        }
    }

    /// `S = Σ_t w_t r_t r_tᵀ = (F B)ᵀ(F B)` (`m × m`, row-major) for parameters θ.
    fn residual_cross_products(&self, reduced: &Reduced, theta: &[f64]) -> Vec<f64> {
        let (q, m) = (self.shared_dim(), self.mean.action_dim());
        let diagonal = matches!(self.mean, MeanModel::Diagonal { .. });
        let b = Mat::from_fn(q + m, m, |l, j| {
            if l >= q {
                f64::from(u8::from(l - q == j))
            } else if diagonal {
                if l == j { -theta[j] } else { 0.0 }
            } else {
                -theta[j * q + l]
            }
        });
        let fb = &reduced.full * &b;
        let s = fb.transpose() * &fb;
        (0..m * m).map(|e| s[(e / m, e % m)]).collect()
    }

    /// The residual covariance of θ, `S / Σ_t w_t`, restricted as the covariance option asks.
    fn residual_covariance(&self, reduced: &Reduced, theta: &[f64]) -> Vec<f64> {
        let m = self.mean.action_dim();
        let mut cov = self.residual_cross_products(reduced, theta);
        for v in &mut cov {
            *v /= reduced.weight_sum;
        }
        // Exact symmetry, whatever the rounding of the product.
        for i in 0..m {
            for j in 0..i {
                let v = 0.5 * (cov[i * m + j] + cov[j * m + i]);
                cov[i * m + j] = v;
                cov[j * m + i] = v;
            }
        }
        match self.covariance {
            CovarianceFit::Diagonal => {
                for i in 0..m {
                    for j in 0..m {
                        if i != j {
                            cov[i * m + j] = 0.0;
                        }
                    }
                }
            }
            CovarianceFit::Isotropic => {
                let var = (0..m).map(|i| cov[i * m + i]).sum::<f64>() / m as f64;
                cov = CovarianceFit::fixed_isotropic(m, var).into_fixed();
            }
            _ => {}
        }
        cov
    }

    /// Inverse Hessian of the penalized negative log-likelihood at the final Σ.
    fn parameter_covariance(&self, reduced: &Reduced, policy: &GaussianPolicy) -> Result<Vec<f64>> {
        let (q, m, d) = (
            self.shared_dim(),
            self.mean.action_dim(),
            self.mean.n_params(),
        );
        let lambda = self.ridge;
        let sigma = policy.covariance();
        let precision = policy.precision();
        let gram = reduced.r.transpose() * &reduced.r;
        let invert = |h: Mat<f64>| -> Result<Mat<f64>> {
            let llt = h.llt(Side::Lower).map_err(|_| {
                PolicyError::Linalg(
                    "the least-squares Hessian is not numerically positive definite".into(),
                )
            })?;
            Ok(llt.inverse())
        };
        let mut out = vec![0.0; d * d];
        match &self.mean {
            MeanModel::Diagonal { .. } => {
                let h = Mat::from_fn(m, m, |p, r| {
                    precision[p * m + r] * gram[(p, r)]
                        + if p == r {
                            lambda * precision[p * m + p]
                        } else {
                            0.0
                        }
                });
                let inv = invert(h)?;
                for p in 0..m {
                    for r in 0..m {
                        out[p * m + r] = inv[(p, r)];
                    }
                }
            }
            _ => {
                // H = Σ⁻¹ ⊗ (G + λI)  ⇒  H⁻¹ = Σ ⊗ (G + λI)⁻¹, θ index j·q + l.
                let h = Mat::from_fn(q, q, |i, j| {
                    gram[(i, j)] + if i == j { lambda } else { 0.0 }
                });
                let inv = invert(h)?;
                for j in 0..m {
                    for l in 0..q {
                        for jj in 0..m {
                            for ll in 0..q {
                                out[(j * q + l) * d + jj * q + ll] =
                                    sigma[j * m + jj] * inv[(l, ll)];
                            }
                        }
                    }
                }
            }
        }
        Ok(out)
    }
}

impl CovarianceFit {
    fn into_fixed(self) -> Vec<f64> {
        match self {
            CovarianceFit::Fixed(c) => c,
            _ => unreachable!("only called on fixed covariances"),
        }
    }
}

/// Inverse of a lower-triangular matrix with a positive diagonal, by forward substitution.
fn lower_inverse(l: MatRef<'_, f64>) -> Mat<f64> {
    let m = l.nrows();
    let mut inv = Mat::<f64>::zeros(m, m);
    for col in 0..m {
        for i in col..m {
            let mut v = if i == col { 1.0 } else { 0.0 };
            for k in col..i {
                v -= l[(i, k)] * inv[(k, col)];
            }
            inv[(i, col)] = v / l[(i, i)];
        }
    }
    inv
}

/// Number of singular values of `a` above `ε · max(rows, cols) · σ_max`, with `rows` the number
/// of data rows behind `a` (the reduced matrix has fewer).
fn numerical_rank(a: MatRef<'_, f64>, rows: usize) -> Result<usize> {
    let sv = a
        .singular_values()
        .map_err(|e| PolicyError::Linalg(format!("SVD of the design failed: {e:?}")))?;
    let max = sv.first().copied().unwrap_or(0.0);
    if max.is_nan() || max <= 0.0 {
        return Ok(0);
    }
    let tol = f64::EPSILON * rows.max(a.ncols()) as f64 * max;
    Ok(sv.iter().filter(|s| **s > tol).count())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::{GaussianRbfBasis, LinearBasis, PolynomialBasis, StateBasisKind};
    use girl_mdp::rng::stream;
    use girl_mdp::{ActionSampler, DatasetBuilder};
    use proptest::prelude::*;
    use rand::RngExt;

    /// `episodes × horizon` steps: states from `draw_state`, actions from `policy`, one dummy
    /// reward feature.
    pub(crate) fn simulate<P: ActionSampler>(
        policy: &P,
        episodes: usize,
        horizon: usize,
        seed: u64,
        mut draw_state: impl FnMut(&mut girl_mdp::rng::ChaCha8Rng, &mut [f64]),
    ) -> Dataset<'static> {
        let (n, m) = (policy.state_dim(), policy.action_dim());
        let mut rng = stream(seed, 0);
        let mut b = DatasetBuilder::new(n, m, 1);
        b.reserve(episodes * horizon);
        let (mut s, mut a) = (vec![0.0; n], vec![0.0; m]);
        for _ in 0..episodes {
            for _ in 0..horizon {
                draw_state(&mut rng, &mut s);
                policy.sample_action(&s, &mut rng, &mut a);
                b.push_step(&s, &a, &[0.0]).unwrap();
            }
            b.end_episode(false).unwrap();
        }
        b.build().unwrap()
    }

    fn uniform(lo: f64, hi: f64) -> impl FnMut(&mut girl_mdp::rng::ChaCha8Rng, &mut [f64]) {
        move |rng, s| {
            for v in s.iter_mut() {
                *v = rng.random_range(lo..hi);
            }
        }
    }

    /// `(θ̂ − θ) / se` with `se` from the fit's inverse Fisher information.
    fn z_scores(fit: &GaussianFit, truth: &[f64]) -> Vec<f64> {
        let d = truth.len();
        let theta = fit.policy.params();
        (0..d)
            .map(|i| (theta[i] - truth[i]) / fit.parameter_covariance[i * d + i].sqrt())
            .collect()
    }

    fn assert_within_four_se(label: &str, z: &[f64]) {
        println!("{label}: z = {z:.3?}");
        assert!(z.iter().all(|z| z.abs() < 4.0), "{label}: z-scores {z:?}");
    }

    /// Gradient of the penalized NLL at the fit from the policy's own scores:
    /// `−Σ_t w_t g_t + λ Ω θ`, and the scale `Σ_t w_t |g_t|` to compare it to.
    fn penalized_gradient(fit: &GaussianFit, data: &Dataset, ridge: f64) -> (Vec<f64>, f64) {
        let p = &fit.policy;
        let (n, m, d) = (data.state_dim(), data.action_dim(), p.n_params());
        let mut grad = vec![0.0; d];
        let mut g = vec![0.0; d];
        let mut scale = 0.0;
        for t in 0..data.total_steps() {
            p.score(
                &data.states()[t * n..(t + 1) * n],
                &data.actions()[t * m..(t + 1) * m],
                &mut g,
            );
            for i in 0..d {
                grad[i] -= g[i];
                scale += g[i].abs();
            }
        }
        let prec = p.precision();
        match p.mean_model() {
            MeanModel::Diagonal { .. } => {
                for i in 0..d {
                    grad[i] += ridge * prec[i * m + i] * p.params()[i];
                }
            }
            _ => {
                let q = d / m;
                for j in 0..m {
                    for l in 0..q {
                        grad[j * q + l] += ridge
                            * (0..m)
                                .map(|jj| prec[j * m + jj] * p.params()[jj * q + l])
                                .sum::<f64>();
                    }
                }
            }
        }
        (grad, scale)
    }

    fn assert_stationary(fit: &GaussianFit, data: &Dataset, ridge: f64) {
        let (grad, scale) = penalized_gradient(fit, data, ridge);
        for g in &grad {
            assert!(
                g.abs() <= 1e-10 * scale,
                "gradient {grad:?} (scale {scale})"
            );
        }
    }

    #[test]
    fn recovers_rbf_parameters_within_four_standard_errors() {
        // docs/method.md §7.4 (c): 5 RBFs, variance 2, 1000 × 50 samples, s ~ U[−4, 4].
        let truth = vec![1.0, -0.5, 0.3, 0.8, -1.2];
        let model = MeanModel::features(GaussianRbfBasis::paper_rbf_1d());
        let expert = GaussianPolicy::new(model.clone(), truth.clone(), vec![2.0]).unwrap();
        let data = simulate(&expert, 1000, 50, 1, uniform(-4.0, 4.0));
        let fit = GaussianMle::new(model, CovarianceFit::fixed_isotropic(1, 2.0))
            .fit(&data)
            .unwrap();
        assert_eq!((fit.rank, fit.iterations, fit.converged), (5, 1, true));
        assert_within_four_se("rbf", &z_scores(&fit, &truth));
        assert_stationary(&fit, &data, 0.0);
        let direct: f64 = (0..data.total_steps())
            .map(|t| {
                fit.policy
                    .log_density(&data.states()[t..t + 1], &data.actions()[t..t + 1])
            })
            .sum();
        assert!((fit.log_likelihood - direct).abs() <= 1e-9 * direct.abs());
    }

    #[test]
    fn recovers_polynomial_and_linear_parameters() {
        let truth = vec![0.2, -0.7, 0.05, 0.02];
        let model = MeanModel::features(PolynomialBasis::new(1, 3).unwrap());
        let expert = GaussianPolicy::new(model.clone(), truth.clone(), vec![1.0]).unwrap();
        let data = simulate(&expert, 200, 50, 2, uniform(-3.0, 3.0));
        let fit = GaussianMle::new(model, CovarianceFit::fixed_isotropic(1, 1.0))
            .fit(&data)
            .unwrap();
        assert_within_four_se("poly3", &z_scores(&fit, &truth));
        assert_stationary(&fit, &data, 0.0);
    }

    #[test]
    fn joint_fit_with_a_full_covariance_recovers_theta_and_sigma() {
        // Linear 2-D → 2-D with correlated noise; θ is OLS per component (Σ-free), Σ̂ the
        // residual covariance.
        let truth = vec![-0.5, 0.2, 0.1, -0.8];
        let sigma = vec![1.0, 0.6, 0.6, 2.0];
        let model = MeanModel::Linear {
            state_dim: 2,
            action_dim: 2,
        };
        let expert = GaussianPolicy::new(model.clone(), truth.clone(), sigma.clone()).unwrap();
        let data = simulate(&expert, 400, 50, 3, uniform(-3.0, 3.0));
        let fit = GaussianMle::new(model, CovarianceFit::Full)
            .fit(&data)
            .unwrap();
        assert_eq!(fit.iterations, 1);
        assert_within_four_se("linear 2x2", &z_scores(&fit, &truth));
        assert_stationary(&fit, &data, 0.0);
        // Var(Σ̂_ij) ≈ (Σ_ii Σ_jj + Σ_ij²)/T for Gaussian residuals.
        let t = data.total_steps() as f64;
        let cov = fit.policy.covariance();
        let z: Vec<f64> = (0..4)
            .map(|e| {
                let (i, j) = (e / 2, e % 2);
                let se = ((sigma[i * 2 + i] * sigma[j * 2 + j] + sigma[e] * sigma[e]) / t).sqrt();
                (cov[e] - sigma[e]) / se
            })
            .collect();
        assert_within_four_se("sigma 2x2", &z);
    }

    #[test]
    fn diagonal_model_with_full_covariance_is_generalized_least_squares() {
        let truth = vec![-0.4, 0.7, -1.1];
        let sigma = vec![1.0, 0.5, 0.2, 0.5, 1.5, -0.4, 0.2, -0.4, 0.8];
        let model = MeanModel::Diagonal { dim: 3 };
        let expert = GaussianPolicy::new(model.clone(), truth.clone(), sigma.clone()).unwrap();
        let data = simulate(&expert, 200, 50, 4, uniform(-2.0, 2.0));
        let gls = GaussianMle::new(model.clone(), CovarianceFit::Fixed(sigma.clone()))
            .fit(&data)
            .unwrap();
        assert_within_four_se("diagonal GLS", &z_scores(&gls, &truth));
        assert_stationary(&gls, &data, 0.0);
        // GLS is more efficient than per-component OLS here: smaller standard errors.
        let ols = GaussianMle::new(model.clone(), CovarianceFit::Diagonal)
            .fit(&data)
            .unwrap();
        assert_eq!(ols.iterations, 1);
        // The joint MLE alternates and ends at a fixed point of (GLS, residual covariance).
        let joint = GaussianMle::new(model.clone(), CovarianceFit::Full)
            .fit(&data)
            .unwrap();
        assert!(
            joint.converged && joint.iterations > 1,
            "{}",
            joint.iterations
        );
        let refit = GaussianMle::new(
            model,
            CovarianceFit::Fixed(joint.policy.covariance().to_vec()),
        )
        .fit(&data)
        .unwrap();
        for (a, b) in joint.policy.params().iter().zip(refit.policy.params()) {
            assert!((a - b).abs() < 1e-10, "{a} vs {b}");
        }
        assert!(joint.log_likelihood >= gls.log_likelihood - 1e-9);
    }

    #[test]
    fn ridge_solution_is_stationary_for_the_penalized_objective() {
        let truth = vec![0.5, -0.3, 1.0, 0.2, 0.4, -0.6];
        let sigma = vec![0.7, -0.2, -0.2, 0.4];
        let basis = StateBasisKind::from(PolynomialBasis::new(2, 1).unwrap());
        let model = MeanModel::Features {
            basis,
            action_dim: 2,
        };
        let expert = GaussianPolicy::new(model.clone(), truth, sigma.clone()).unwrap();
        let data = simulate(&expert, 20, 10, 5, uniform(-1.0, 1.0));
        for ridge in [0.0, 0.5, 30.0] {
            let fit = GaussianMle::new(model.clone(), CovarianceFit::Fixed(sigma.clone()))
                .with_ridge(ridge)
                .fit(&data)
                .unwrap();
            assert_stationary(&fit, &data, ridge);
        }
        let diag = MeanModel::Diagonal { dim: 2 };
        let expert = GaussianPolicy::new(diag.clone(), vec![0.3, -0.9], sigma.clone()).unwrap();
        let data = simulate(&expert, 20, 10, 6, uniform(-1.0, 1.0));
        let fit = GaussianMle::new(diag, CovarianceFit::Fixed(sigma))
            .with_ridge(3.0)
            .fit(&data)
            .unwrap();
        assert_stationary(&fit, &data, 3.0);
    }

    #[test]
    fn rank_deficient_designs_are_typed_errors_and_a_ridge_fixes_them() {
        let model = MeanModel::features(PolynomialBasis::new(1, 3).unwrap());
        let expert = GaussianPolicy::new(model.clone(), vec![0.0; 4], vec![1.0]).unwrap();
        // Every state is 1: [1, s, s², s³] has four identical columns.
        let data = simulate(&expert, 5, 10, 7, |_, s| s[0] = 1.0);
        let mle = GaussianMle::new(model.clone(), CovarianceFit::fixed_isotropic(1, 1.0));
        assert_eq!(
            mle.fit(&data),
            Err(PolicyError::RankDeficient {
                rank: 1,
                n_params: 4
            })
        );
        let fit = mle.clone().with_ridge(1e-3).fit(&data).unwrap();
        assert_eq!(fit.rank, 1);
        // Fewer samples than parameters.
        let rbf = MeanModel::features(GaussianRbfBasis::paper_rbf_1d());
        let expert = GaussianPolicy::new(rbf.clone(), vec![0.0; 5], vec![1.0]).unwrap();
        let data = simulate(&expert, 1, 3, 8, uniform(-4.0, 4.0));
        let mle = GaussianMle::new(rbf, CovarianceFit::fixed_isotropic(1, 1.0));
        assert_eq!(
            mle.fit(&data),
            Err(PolicyError::RankDeficient {
                rank: 3,
                n_params: 5
            })
        );
        assert!(mle.with_ridge(1e-6).fit(&data).is_ok());
        // A state component that is always zero in a diagonal model.
        let diag = MeanModel::Diagonal { dim: 2 };
        let expert =
            GaussianPolicy::new(diag.clone(), vec![0.5, 0.5], vec![1.0, 0.3, 0.3, 1.0]).unwrap();
        let data = simulate(&expert, 2, 10, 9, |rng, s| {
            s[0] = rng.random_range(-1.0..1.0);
            s[1] = 0.0;
        });
        let mle = GaussianMle::new(diag, CovarianceFit::Fixed(vec![1.0, 0.3, 0.3, 1.0]));
        assert_eq!(
            mle.fit(&data),
            Err(PolicyError::RankDeficient {
                rank: 1,
                n_params: 2
            })
        );
        let fit = mle.with_ridge(0.1).fit(&data).unwrap();
        assert!(fit.policy.params()[1].abs() < 1e-12);
        assert_eq!(
            PolicyError::RankDeficient {
                rank: 1,
                n_params: 2
            }
            .to_string(),
            "the design matrix has rank 1 but the policy has 2 parameters: the maximum-likelihood \
             estimate is not unique (add a ridge penalty or more varied states)"
        );
    }

    #[test]
    fn integer_weights_are_repeated_steps() {
        let model = MeanModel::features(GaussianRbfBasis::paper_rbf_1d());
        let expert = GaussianPolicy::new(model.clone(), vec![0.5; 5], vec![1.0]).unwrap();
        let data = simulate(&expert, 4, 10, 10, uniform(-4.0, 4.0));
        let weights: Vec<f64> = (0..40).map(|t| f64::from(t % 3)).collect();
        let mut b = DatasetBuilder::new(1, 1, 1);
        for t in 0..40 {
            for _ in 0..(t % 3) {
                b.push_step(&data.states()[t..t + 1], &data.actions()[t..t + 1], &[0.0])
                    .unwrap();
            }
        }
        b.end_episode(false).unwrap();
        let repeated = b.build().unwrap();
        let mle = GaussianMle::new(model, CovarianceFit::Isotropic);
        let w = mle.fit_weighted(&data, &weights).unwrap();
        let r = mle.fit(&repeated).unwrap();
        for (a, b) in w.policy.params().iter().zip(r.policy.params()) {
            assert!((a - b).abs() < 1e-10);
        }
        assert!((w.policy.covariance()[0] - r.policy.covariance()[0]).abs() < 1e-12);
        assert!((w.log_likelihood - r.log_likelihood).abs() < 1e-9);
        assert!(matches!(
            mle.fit_weighted(&data, &weights[1..]),
            Err(PolicyError::InvalidWeights(_))
        ));
        let mut bad = weights.clone();
        bad[3] = -1.0;
        assert!(matches!(
            mle.fit_weighted(&data, &bad),
            Err(PolicyError::InvalidWeights(_))
        ));
        assert!(matches!(
            mle.fit_weighted(&data, &[0.0; 40]),
            Err(PolicyError::InvalidWeights(_))
        ));
    }

    #[test]
    fn a_huge_basis_is_refused_before_allocating() {
        // Degree 100000 in one dimension: a 100002 x 100002 design (80 GB); used to abort in an
        // allocation.
        let expert =
            GaussianPolicy::new(MeanModel::Diagonal { dim: 1 }, vec![0.5], vec![1.0]).unwrap();
        let data = simulate(&expert, 2, 5, 3, uniform(-1.0, 1.0));
        let huge = MeanModel::features(PolynomialBasis::new(1, 100_000).unwrap());
        let e = GaussianMle::new(huge, CovarianceFit::Isotropic)
            .fit(&data)
            .unwrap_err();
        assert!(
            matches!(&e, PolicyError::Mdp(girl_mdp::MdpError::TooLarge(t)) if t.bytes == Some(100_002 * 100_002 * 8)),
            "{e:?}"
        );
        assert!(e.to_string().contains("design matrix"), "{e}");
        // A degree whose component count overflows is refused by the basis itself.
        assert!(matches!(
            PolynomialBasis::new(2, usize::MAX),
            Err(PolicyError::Dimension(_))
        ));
    }

    #[test]
    fn mismatched_data_and_bad_options_are_typed_errors() {
        let expert = GaussianPolicy::new(
            MeanModel::Diagonal { dim: 2 },
            vec![0.1, 0.2],
            vec![1.0, 0.0, 0.0, 1.0],
        )
        .unwrap();
        let data = simulate(&expert, 2, 5, 11, uniform(-1.0, 1.0));
        let linear1 = MeanModel::features(LinearBasis::new(1).unwrap());
        assert_eq!(
            GaussianMle::new(linear1.clone(), CovarianceFit::Isotropic).fit(&data),
            Err(PolicyError::DatasetShape {
                what: "state dimension",
                expected: 1,
                found: 2
            })
        );
        let two_to_one = MeanModel::Linear {
            state_dim: 2,
            action_dim: 1,
        };
        assert!(matches!(
            GaussianMle::new(two_to_one, CovarianceFit::Isotropic).fit(&data),
            Err(PolicyError::DatasetShape {
                what: "action dimension",
                ..
            })
        ));
        let diag = MeanModel::Diagonal { dim: 2 };
        assert!(matches!(
            GaussianMle::new(diag.clone(), CovarianceFit::Full)
                .with_ridge(-1.0)
                .fit(&data),
            Err(PolicyError::InvalidParameter(p)) if p.name == "ridge"
        ));
        assert!(matches!(
            GaussianMle::new(diag, CovarianceFit::Fixed(vec![1.0])).fit(&data),
            Err(PolicyError::CovarianceShape { .. })
        ));
    }

    #[test]
    fn fits_are_deterministic_for_a_seed() {
        let model = MeanModel::features(GaussianRbfBasis::paper_rbf_1d());
        let expert = GaussianPolicy::new(model.clone(), vec![0.3; 5], vec![2.0]).unwrap();
        let fit = |seed| {
            let data = simulate(&expert, 20, 50, seed, uniform(-4.0, 4.0));
            GaussianMle::new(model.clone(), CovarianceFit::Full)
                .fit(&data)
                .unwrap()
        };
        assert_eq!(fit(12), fit(12));
        assert_ne!(fit(12), fit(13));
    }

    #[test]
    fn non_isotropic_fixed_covariance_does_not_change_shared_regressor_fits() {
        let basis = StateBasisKind::from(GaussianRbfBasis::paper_rbf_1d());
        let model = MeanModel::Features {
            basis,
            action_dim: 2,
        };
        let expert = GaussianPolicy::new(
            model.clone(),
            (0..10).map(|i| f64::from(i) * 0.1).collect(),
            vec![1.0, 0.4, 0.4, 0.5],
        )
        .unwrap();
        let data = simulate(&expert, 10, 30, 14, uniform(-4.0, 4.0));
        let a = GaussianMle::new(
            model.clone(),
            CovarianceFit::Fixed(vec![1.0, 0.4, 0.4, 0.5]),
        )
        .with_ridge(0.2)
        .fit(&data)
        .unwrap();
        let b = GaussianMle::new(model, CovarianceFit::Fixed(vec![3.0, -1.0, -1.0, 7.0]))
            .with_ridge(0.2)
            .fit(&data)
            .unwrap();
        for (x, y) in a.policy.params().iter().zip(b.policy.params()) {
            assert!((x - y).abs() <= 1e-10 * x.abs().max(1.0));
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 32, rng_seed: proptest::test_runner::RngSeed::Fixed(13), ..ProptestConfig::default() })]

        /// docs/method.md §7.4: the fitted θ does not depend on the fixed variance (with or without
        /// ridge), so neither does ω̂.
        #[test]
        fn fitted_theta_does_not_depend_on_the_fixed_variance(
            kind in 0usize..4,
            variance in 0.01f64..100.0,
            ridge in prop_oneof![Just(0.0), 0.01f64..10.0],
            seed in 0u64..1000,
        ) {
            let model = match kind {
                0 => MeanModel::features(LinearBasis::new(1).unwrap()),
                1 => MeanModel::features(PolynomialBasis::new(1, 3).unwrap()),
                2 => MeanModel::features(GaussianRbfBasis::paper_rbf_1d()),
                _ => MeanModel::Diagonal { dim: 1 },
            };
            let d = model.n_params();
            let expert = GaussianPolicy::new(model.clone(), vec![0.4; d], vec![1.0]).unwrap();
            let data = simulate(&expert, 4, 50, seed, uniform(-3.0, 3.0));
            let fit = |v: f64| GaussianMle::new(model.clone(), CovarianceFit::fixed_isotropic(1, v))
                .with_ridge(ridge)
                .fit(&data)
                .unwrap();
            let (a, b) = (fit(1.0), fit(variance));
            for (x, y) in a.policy.params().iter().zip(b.policy.params()) {
                prop_assert!((x - y).abs() <= 1e-10 * x.abs().max(1.0), "{x} vs {y}");
            }
        }
    }
}
