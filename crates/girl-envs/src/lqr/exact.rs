//! Closed forms for a Gaussian linear policy `a ~ N(K s, Σ)` on the LQR (docs/method.md §2–§3):
//! values, Jacobians, state second moments and the eNAC target.

use faer::linalg::solvers::Solve;
use faer::{Mat, Side};
use girl_policy::{ActionSampler, DifferentiablePolicy, GaussianPolicy, MeanModel};

use super::{Horizon, Lqr, check_shape};
use crate::linalg::{all_finite, is_diagonal, spectral_radius, stein, symmetrized, trace_product};
use crate::{EnvError, Result};

/// How the policy parameters θ map to the gain `K`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    /// θ = diag K (`d = n = m`).
    Diagonal,
    /// θ = K row-major (`d = m·n`).
    Linear,
}

/// A Gaussian linear policy in matrix form.
#[derive(Debug, Clone)]
pub(crate) struct View {
    pub(crate) kind: Kind,
    /// `K` (`m × n`).
    pub(crate) k: Mat<f64>,
    /// `Σ` (`m × m`).
    pub(crate) sigma: Mat<f64>,
    /// `Σ⁻¹`.
    pub(crate) precision: Mat<f64>,
    /// Number of parameters `d`.
    pub(crate) d: usize,
}

impl View {
    /// The gradient w.r.t. θ from the gradient `G = ∂J/∂K` (`m × n`): `G_pp` for the diagonal
    /// model, `G` row-major for the linear one.
    pub(crate) fn restrict(&self, g: &Mat<f64>) -> Vec<f64> {
        match self.kind {
            Kind::Diagonal => (0..self.d).map(|p| g[(p, p)]).collect(),
            Kind::Linear => (0..g.nrows())
                .flat_map(|j| (0..g.ncols()).map(move |k| (j, k)))
                .map(|(j, k)| g[(j, k)])
                .collect(),
        }
    }

    /// `E[g gᵀ]` (`d × d`) for a state with second moment `M = E[s sᵀ]`. The whitened residual
    /// `r = Σ⁻¹(a − Ks)` is independent of `s` with `E[r rᵀ] = Σ⁻¹`, so for the diagonal model
    /// (`g_p = s_p r_p`) `E[g_p g_p'] = Σ⁻¹_{pp'} M_{pp'}` (a Hadamard product) and for the
    /// linear model (`g_{jn+k} = r_j s_k`) `E[g_{jn+k} g_{j'n+k'}] = Σ⁻¹_{jj'} M_{kk'}`
    /// (`Σ⁻¹ ⊗ M`).
    pub(crate) fn score_second_moment(&self, m: &Mat<f64>) -> Mat<f64> {
        let w = &self.precision;
        match self.kind {
            Kind::Diagonal => Mat::from_fn(self.d, self.d, |p, q| w[(p, q)] * m[(p, q)]),
            Kind::Linear => {
                let n = m.nrows();
                Mat::from_fn(self.d, self.d, |a, b| w[(a / n, b / n)] * m[(a % n, b % n)])
            }
        }
    }
}

impl Lqr {
    /// The policy as `(K, Σ)`, after checking its dimensions and mean model.
    pub(crate) fn view(&self, policy: &GaussianPolicy) -> Result<View> {
        let (n, m) = (self.state_dim(), self.action_dim());
        check_shape(
            "policy state dimension",
            n,
            ActionSampler::state_dim(policy),
        )?;
        check_shape(
            "policy action dimension",
            m,
            ActionSampler::action_dim(policy),
        )?;
        let kind = match policy.mean_model() {
            MeanModel::Diagonal { .. } => Kind::Diagonal,
            MeanModel::Linear { .. } => Kind::Linear,
            other => {
                return Err(EnvError::UnsupportedPolicy(format!(
                    "the LQR closed forms need a mean K s (Diagonal or Linear), got {other:?}"
                )));
            }
        };
        let kf = policy.gain_matrix();
        let k = Mat::from_fn(m, n, |i, j| kf[i * n + j]);
        let cov = policy.covariance();
        let sigma = Mat::from_fn(m, m, |i, j| cov[i * m + j]);
        let precision = sigma
            .llt(Side::Lower)
            .map_err(|_| EnvError::NotPositiveDefinite {
                what: "the policy covariance".into(),
                semidefinite: false,
            })?
            .solve(Mat::<f64>::identity(m, m));
        Ok(View {
            kind,
            k,
            sigma,
            precision: symmetrized(&precision),
            d: policy.n_params(),
        })
    }

    /// The closed loop `F = A + BK`.
    pub(crate) fn closed_loop(&self, k: &Mat<f64>) -> Mat<f64> {
        &self.a + &self.b * k
    }

    /// `√γ·ρ(F) < 1`, else [`EnvError::GainNotStabilizing`]; also rejects `γ = 1`.
    pub(crate) fn check_stabilizing(&self, f: &Mat<f64>) -> Result<()> {
        if self.gamma >= 1.0 {
            return Err(EnvError::UndiscountedInfiniteHorizon);
        }
        let rho = spectral_radius(f.as_ref())?;
        let limit = self.gamma.sqrt().recip();
        if rho.is_nan() || rho >= limit {
            let component = is_diagonal(f.as_ref()).then(|| {
                (0..f.nrows())
                    .max_by(|&i, &j| f[(i, i)].abs().total_cmp(&f[(j, j)].abs()))
                    .unwrap_or(0)
            });
            return Err(EnvError::GainNotStabilizing {
                spectral_radius: rho,
                limit,
                component,
            });
        }
        Ok(())
    }

    /// `M_t = E[s_t s_tᵀ]` for `t < steps`: `M₀` from the initial state and
    /// `M_{t+1} = F M_t Fᵀ + BΣBᵀ`.
    pub(super) fn moments(&self, v: &View, f: &Mat<f64>, steps: usize) -> Vec<Mat<f64>> {
        let noise = &self.b * &v.sigma * self.b.transpose();
        let mut out = Vec::with_capacity(steps);
        let mut m = self.initial_second_moment();
        for t in 0..steps {
            if t + 1 < steps {
                let next = symmetrized(&(f * &m * f.transpose() + &noise));
                out.push(m);
                m = next;
            } else {
                out.push(m.clone());
            }
        }
        out
    }

    /// The state second moments `M_t = E[s_t s_tᵀ]`, `t = 0..steps−1`, under `policy`:
    /// `M_{t+1} = (A + BK) M_t (A + BK)ᵀ + BΣBᵀ` from `M₀ = E[s0 s0ᵀ]` (docs/method.md §2).
    pub fn state_second_moments(
        &self,
        policy: &GaussianPolicy,
        steps: usize,
    ) -> Result<Vec<Mat<f64>>> {
        let v = self.view(policy)?;
        let f = self.closed_loop(&v.k);
        let out = self.moments(&v, &f, steps);
        if out.iter().any(|m| !all_finite(m.as_ref())) {
            return Err(EnvError::NonFinite {
                what: "the state second moments (the closed loop diverges)".into(),
            });
        }
        Ok(out)
    }

    /// `Q_r + KᵀR_rK`.
    fn closed_loop_cost(&self, r: usize, k: &Mat<f64>) -> Mat<f64> {
        symmetrized(&(&self.q[r] + k.transpose() * &self.r[r] * k))
    }

    /// The backward recursion of docs/method.md §2 for objective `r`: `P⁽⁰⁾ = 0`, `c⁽⁰⁾ = 0`,
    /// `P⁽ʰ⁾ = Q_r + KᵀR_rK + γFᵀP⁽ʰ⁻¹⁾F`, `c⁽ʰ⁾ = tr(Σ(R_r + γBᵀP⁽ʰ⁻¹⁾B)) + γc⁽ʰ⁻¹⁾`.
    /// Returns `P⁽⁰⁾ … P⁽ᵀ⁾` and `c⁽ᵀ⁾`.
    pub(super) fn backward(
        &self,
        v: &View,
        f: &Mat<f64>,
        r: usize,
        horizon: usize,
    ) -> (Vec<Mat<f64>>, f64) {
        let n = self.state_dim();
        let g = self.gamma;
        let qk = self.closed_loop_cost(r, &v.k);
        let mut ps = Vec::with_capacity(horizon + 1);
        ps.push(Mat::<f64>::zeros(n, n));
        let mut c = 0.0;
        for h in 1..=horizon {
            let prev = &ps[h - 1];
            let noise = &self.r[r] + g * (self.b.transpose() * prev * &self.b);
            c = trace_product(v.sigma.as_ref(), noise.as_ref()) + g * c;
            let next = symmetrized(&(&qk + g * (f.transpose() * prev * f)));
            ps.push(next);
        }
        (ps, c)
    }

    /// The infinite-horizon value matrix of objective `r`: the solution of the discounted
    /// Lyapunov equation `P_r = Q_r + KᵀR_rK + γFᵀP_rF` (caller checked stability).
    pub(super) fn lyapunov_value(&self, v: &View, f: &Mat<f64>, r: usize) -> Result<Mat<f64>> {
        let s = self.closed_loop_cost(r, &v.k);
        Ok(symmetrized(&stein(
            f.as_ref(),
            self.gamma,
            s.as_ref(),
            false,
        )?))
    }

    /// Exact `J_1 … J_q` (reward features are negative costs, so every `J_r ≤ 0`) of a Gaussian
    /// policy `a ~ N(K s, Σ)` (`MeanModel::Diagonal` or `Linear`), from docs/method.md §2 with
    /// `F = A + BK`, `M₀ = E[s0 s0ᵀ]`:
    ///
    /// - [`Horizon::Infinite`]: `J_r = −[tr(P_r M₀) + tr(Σ(R_r + γBᵀP_rB))/(1 − γ)]`, `P_r` the
    ///   solution of `P_r = Q_r + KᵀR_rK + γFᵀP_rF` (Smith doubling, exact to rounding).
    ///   Requires `γ < 1` and `√γ·ρ(F) < 1`.
    /// - [`Horizon::Finite`]`(T)`: `J_r^T = −[tr(P⁽ᵀ⁾M₀) + c⁽ᵀ⁾]` with the backward recursion
    ///   `P⁽ʰ⁾ = Q_r + KᵀR_rK + γFᵀP⁽ʰ⁻¹⁾F`, `c⁽ʰ⁾ = tr(Σ(R_r + γBᵀP⁽ʰ⁻¹⁾B)) + γc⁽ʰ⁻¹⁾` from
    ///   `P⁽⁰⁾ = 0`, `c⁽⁰⁾ = 0`. This is what Monte-Carlo returns over `T`-step episodes
    ///   converge to; any `γ ∈ (0, 1]`, any gain.
    ///
    /// Errors: wrong policy dimensions or mean model, `γ = 1` with `Infinite`, a non-stabilizing
    /// gain with `Infinite`, or an overflow ([`EnvError::NonFinite`]).
    pub fn exact_values(&self, policy: &GaussianPolicy, horizon: Horizon) -> Result<Vec<f64>> {
        let v = self.view(policy)?;
        let f = self.closed_loop(&v.k);
        let m0 = self.initial_second_moment();
        let g = self.gamma;
        let mut out = Vec::with_capacity(self.n_objectives());
        match horizon {
            Horizon::Infinite => {
                self.check_stabilizing(&f)?;
                for r in 0..self.n_objectives() {
                    let p = self.lyapunov_value(&v, &f, r)?;
                    let noise = &self.r[r] + g * (self.b.transpose() * &p * &self.b);
                    out.push(
                        -(trace_product(p.as_ref(), m0.as_ref())
                            + trace_product(v.sigma.as_ref(), noise.as_ref()) / (1.0 - g)),
                    );
                }
            }
            Horizon::Finite(t) => {
                for r in 0..self.n_objectives() {
                    let (ps, c) = self.backward(&v, &f, r, t);
                    out.push(-(trace_product(ps[t].as_ref(), m0.as_ref()) + c));
                }
            }
        }
        if out.iter().any(|x| !x.is_finite()) {
            return Err(EnvError::NonFinite {
                what: "the exact values (the closed loop diverges numerically)".into(),
            });
        }
        Ok(out)
    }

    /// `Σ_{t<T} γ^{power·t} · (−2(R_rK + γBᵀP_r⁽ᵀ⁻ᵗ⁻¹⁾F)M_t)` restricted to θ, as a `d × q`
    /// matrix: `power = 1` is the finite-horizon gradient, `power = 2` the eNAC cross moment.
    fn per_step_gradient_sum(&self, v: &View, horizon: usize, power: i32) -> Mat<f64> {
        let f = self.closed_loop(&v.k);
        let moments = self.moments(v, &f, horizon);
        let g = self.gamma;
        let q = self.n_objectives();
        let mut out = Mat::<f64>::zeros(v.d, q);
        for r in 0..q {
            let (ps, _) = self.backward(v, &f, r, horizon.saturating_sub(1));
            let rk = &self.r[r] * &v.k;
            let mut acc = Mat::<f64>::zeros(self.action_dim(), self.state_dim());
            for (t, mt) in moments.iter().enumerate() {
                let p = &ps[horizon - t - 1];
                let e = &rk + g * (self.b.transpose() * p * &f);
                acc += (-2.0 * g.powi(power * t as i32)) * (e * mt);
            }
            for (p, x) in v.restrict(&acc).into_iter().enumerate() {
                out[(p, r)] = x;
            }
        }
        out
    }

    /// Exact Jacobian `D` (`d × q`): `D[p][r] = ∂J_r/∂θ_p`, rows in the policy's θ order
    /// (`∂J/∂K_pp` for `MeanModel::Diagonal`, the row-major entries of `∂J/∂K` for `Linear`),
    /// columns the objectives (docs/method.md §1–§2). With `E_r(P) = R_rK + γBᵀPF`:
    ///
    /// - [`Horizon::Infinite`]: differentiating the Lyapunov equation gives
    ///   `dP = Σ_k γ^k F^{kᵀ} (dKᵀE_r + E_rᵀdK) F^k` with `P = P_r`, and
    ///   `dJ_r = −tr(dP·M̃)` with `M̃ = M₀ + γ/(1 − γ)·BΣBᵀ`; by the adjoint identity
    ///   `∂J_r/∂K = −2 E_r(P_r) X` where `X = M̃ + γFXFᵀ` is the dual Lyapunov solution (the
    ///   discounted state second moment `Σ_t γ^t M_t`). Requires `γ < 1`, `√γ·ρ(F) < 1`.
    /// - [`Horizon::Finite`]`(T)`: `∂J_r/∂K = Σ_{t<T} −2γ^t E_r(P_r⁽ᵀ⁻ᵗ⁻¹⁾) M_t`, with
    ///   `M_{t+1} = F M_t Fᵀ + BΣBᵀ` and `P⁽ʰ⁾` the backward recursion of
    ///   [`exact_values`](Self::exact_values); the `t`-th term is the gradient with respect to
    ///   the gain used at step `t` only.
    pub fn exact_jacobian(&self, policy: &GaussianPolicy, horizon: Horizon) -> Result<Mat<f64>> {
        let v = self.view(policy)?;
        let out = match horizon {
            Horizon::Infinite => {
                let f = self.closed_loop(&v.k);
                self.check_stabilizing(&f)?;
                let g = self.gamma;
                let noise = &self.b * &v.sigma * self.b.transpose();
                let mt = self.initial_second_moment() + (g / (1.0 - g)) * noise;
                let x = symmetrized(&stein(f.as_ref(), g, mt.as_ref(), true)?);
                let mut out = Mat::<f64>::zeros(v.d, self.n_objectives());
                for r in 0..self.n_objectives() {
                    let p = self.lyapunov_value(&v, &f, r)?;
                    let e = &self.r[r] * &v.k + g * (self.b.transpose() * &p * &f);
                    let grad = -2.0 * (e * &x);
                    for (i, val) in v.restrict(&grad).into_iter().enumerate() {
                        out[(i, r)] = val;
                    }
                }
                out
            }
            Horizon::Finite(t) => self.per_step_gradient_sum(&v, t, 1),
        };
        if !all_finite(out.as_ref()) {
            return Err(EnvError::NonFinite {
                what: "the exact Jacobian (the closed loop diverges numerically)".into(),
            });
        }
        Ok(out)
    }

    /// `Σ_{t<T} γ^{power·t} E[g_t g_tᵀ]` over the episode length `T =`
    /// [`horizon`](Self::horizon).
    fn score_moment_sum(&self, policy: &GaussianPolicy, power: i32) -> Result<Mat<f64>> {
        let v = self.view(policy)?;
        let f = self.closed_loop(&v.k);
        let mut out = Mat::<f64>::zeros(v.d, v.d);
        for (t, m) in self.moments(&v, &f, self.horizon).iter().enumerate() {
            out += self.gamma.powi(power * t as i32) * v.score_second_moment(m);
        }
        let out = symmetrized(&out);
        if !all_finite(out.as_ref()) {
            return Err(EnvError::NonFinite {
                what: "the score second moments (the closed loop diverges numerically)".into(),
            });
        }
        Ok(out)
    }

    /// The discounted Fisher matrix `F_γ = Σ_{t<T} γ^t E[g_t g_tᵀ]` (`d × d`, unnormalised) over
    /// the episode length `T =` [`horizon`](Self::horizon) (docs/method.md §3), with
    /// `g_t = ∇_θ log π(a_t|s_t)`. The whitened residual `Σ⁻¹(a − Ks)` is independent of `s`
    /// with covariance `Σ⁻¹`, so `E[g_t g_tᵀ] = Σ⁻¹ ∘ M_t` (Hadamard) for `MeanModel::Diagonal`
    /// and `Σ⁻¹ ⊗ M_t` (θ row-major) for `MeanModel::Linear`, `M_t = E[s_t s_tᵀ]`.
    pub fn discounted_fisher(&self, policy: &GaussianPolicy) -> Result<Mat<f64>> {
        self.score_moment_sum(policy, 1)
    }

    /// The eNAC normal matrix `Σ_{t<T} γ^{2t} E[g_t g_tᵀ]` (`d × d`): the population
    /// `E[ψψᵀ]` of the discounted score sum `ψ = Σ_t γ^t g_t` (cross terms vanish because
    /// `E[g_t | history] = 0`), docs/method.md §3. Same closed form of `E[g_t g_tᵀ]` as
    /// [`discounted_fisher`](Self::discounted_fisher).
    pub fn enac_normal_matrix(&self, policy: &GaussianPolicy) -> Result<Mat<f64>> {
        self.score_moment_sum(policy, 2)
    }

    /// The eNAC cross moment `E[ψ R_r] = Σ_{t<T} γ^t ∂J_r/∂θ⁽ᵗ⁾` (`d × q`), docs/method.md §3, where
    /// `∂J_r/∂θ⁽ᵗ⁾` is the gradient with respect to the parameters used at step `t` only:
    /// `−2γ^t (R_rK + γBᵀP_r⁽ᵀ⁻ᵗ⁻¹⁾F) M_t` restricted to θ (see
    /// [`exact_jacobian`](Self::exact_jacobian)), `T =` [`horizon`](Self::horizon).
    pub fn enac_cross_moment(&self, policy: &GaussianPolicy) -> Result<Mat<f64>> {
        let v = self.view(policy)?;
        let out = self.per_step_gradient_sum(&v, self.horizon, 2);
        if !all_finite(out.as_ref()) {
            return Err(EnvError::NonFinite {
                what: "the eNAC cross moment (the closed loop diverges numerically)".into(),
            });
        }
        Ok(out)
    }

    /// The population least-squares slope that eNAC converges to (docs/method.md §3):
    /// `x* = (Σ_{t<T} γ^{2t} E[g_t g_tᵀ])⁻¹ Σ_{t<T} γ^t ∂J_r/∂θ⁽ᵗ⁾` (`d × q`), i.e.
    /// [`enac_normal_matrix`](Self::enac_normal_matrix)⁻¹ ·
    /// [`enac_cross_moment`](Self::enac_cross_moment), over `T =` [`horizon`](Self::horizon)
    /// steps. When the score spans the advantage's action-linear part (diagonal gain on a
    /// decoupled LQR, or a full linear gain) `x* = F_γ⁻¹ ∇J_r^T + O(γ^T)`.
    ///
    /// Errors: as [`exact_values`](Self::exact_values) for the finite horizon, and
    /// [`EnvError::NotPositiveDefinite`] when the normal matrix is singular (e.g. `T = 1` with
    /// a fixed start and a full gain with `n > 1`: `Σ⁻¹ ⊗ s0 s0ᵀ` has rank `m`).
    pub fn enac_target(&self, policy: &GaussianPolicy) -> Result<Mat<f64>> {
        let normal = self.enac_normal_matrix(policy)?;
        let cross = self.enac_cross_moment(policy)?;
        let llt = normal
            .llt(Side::Lower)
            .map_err(|_| EnvError::NotPositiveDefinite {
                what: "the eNAC normal matrix Σ_t γ^{2t} E[g_t g_tᵀ]".into(),
                semidefinite: false,
            })?;
        Ok(llt.solve(&cross))
    }
}
