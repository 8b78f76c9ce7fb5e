use std::fmt;
use std::str::FromStr;

/// The five policy-gradient estimators of the paper (Table 1: R, RB, G, GB, eNAC), as specified
/// in `docs/method.md` §3.
///
/// Every estimator is linear in the reward (baselines included), so each returns the whole
/// `d × q` Jacobian `D = D_θ J` for all `q` reward features in one pass over the dataset.
///
/// Names: [`Display`](fmt::Display) writes the short name (`r`, `rb`, `g`, `gb`, `enac`);
/// [`FromStr`] accepts the short name, the long name ([`Estimator::long_name`]) or the paper
/// label ([`Estimator::paper_label`]), case-insensitively, with `-` and `_` interchangeable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Estimator {
    /// REINFORCE (Williams 1992): `ĝ_r = (1/N) Σ_i S⁽ⁱ⁾ R_{i,r}`, with the undiscounted episode
    /// score `S⁽ⁱ⁾ = Σ_t g_t⁽ⁱ⁾` and the discounted feature return `R_{i,r} = Σ_t γᵗ φ_r(s_t, a_t)`.
    Reinforce,
    /// REINFORCE with the variance-minimising baseline per parameter component `p` and feature
    /// `r` (Peters & Schaal 2008): `b_{p,r} = Σ_i (S_p⁽ⁱ⁾)² R_{i,r} / Σ_i (S_p⁽ⁱ⁾)²` (0 when the
    /// denominator is 0) and `ĝ_{p,r} = (1/N) Σ_i S_p⁽ⁱ⁾ (R_{i,r} − b_{p,r})`. Needs `N ≥ 2`.
    ReinforceBaseline,
    /// GPOMDP / policy-gradient theorem form (Baxter & Bartlett 2001):
    /// `ĝ_r = (1/N) Σ_i Σ_t S_t⁽ⁱ⁾ γᵗ φ_r(s_t⁽ⁱ⁾, a_t⁽ⁱ⁾)` with the running score `S_t = Σ_{k≤t} g_k`.
    Gpomdp,
    /// GPOMDP with the variance-minimising baseline per component `p`, feature `r` and time step
    /// `t` (Peters & Schaal 2008): `b_{p,r,t} = Σ_i (S_{t,p}⁽ⁱ⁾)² γᵗφ_r⁽ⁱ⁾(t) / Σ_i (S_{t,p}⁽ⁱ⁾)²`
    /// over the episodes that reach step `t` (0 when the denominator is 0), and
    /// `ĝ_{p,r} = (1/N) Σ_i Σ_t S_{t,p}⁽ⁱ⁾ (γᵗφ_r⁽ⁱ⁾(t) − b_{p,r,t})`. Needs `N ≥ 2`.
    GpomdpBaseline,
    /// Episodic natural actor-critic (Peters & Schaal 2008): least-squares regression of
    /// `R_{i,r}` on `ψ_i = [Σ_t γᵗ g_t⁽ⁱ⁾ ; 1] ∈ R^{d+1}` through the normal equations
    /// `(Σ_i ψ_i ψ_iᵀ) x = Σ_i ψ_i R_{i,r}`; the first `d` coefficients are the natural gradient,
    /// the last is the fitted baseline.
    Enac,
}

impl Estimator {
    /// All five, in the paper's order (R, RB, G, GB, eNAC).
    pub const ALL: [Estimator; 5] = [
        Estimator::Reinforce,
        Estimator::ReinforceBaseline,
        Estimator::Gpomdp,
        Estimator::GpomdpBaseline,
        Estimator::Enac,
    ];

    /// Short name: `r`, `rb`, `g`, `gb`, `enac` (what [`Display`](fmt::Display) writes).
    pub fn short_name(self) -> &'static str {
        match self {
            Estimator::Reinforce => "r",
            Estimator::ReinforceBaseline => "rb",
            Estimator::Gpomdp => "g",
            Estimator::GpomdpBaseline => "gb",
            Estimator::Enac => "enac",
        }
    }

    /// Long name: `reinforce`, `reinforce-baseline`, `gpomdp`, `gpomdp-baseline`, `enac`.
    pub fn long_name(self) -> &'static str {
        match self {
            Estimator::Reinforce => "reinforce",
            Estimator::ReinforceBaseline => "reinforce-baseline",
            Estimator::Gpomdp => "gpomdp",
            Estimator::GpomdpBaseline => "gpomdp-baseline",
            Estimator::Enac => "enac",
        }
    }

    /// The label used in the paper's tables and figures: `R`, `RB`, `G`, `GB`, `eNAC`.
    pub fn paper_label(self) -> &'static str {
        match self {
            Estimator::Reinforce => "R",
            Estimator::ReinforceBaseline => "RB",
            Estimator::Gpomdp => "G",
            Estimator::GpomdpBaseline => "GB",
            Estimator::Enac => "eNAC",
        }
    }

    /// Whether the estimator fits a baseline on the same data (RB, GB): these need `N ≥ 2`
    /// episodes (with `N = 1` they are identically 0) and carry an `O(1/N)` bias.
    pub fn uses_baseline(self) -> bool {
        matches!(
            self,
            Estimator::ReinforceBaseline | Estimator::GpomdpBaseline
        )
    }
}

impl fmt::Display for Estimator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.short_name())
    }
}

/// The name given to [`Estimator::from_str`] is none of the accepted spellings.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown policy-gradient estimator {0:?} (expected one of r, rb, g, gb, enac, or reinforce, \
     reinforce-baseline, gpomdp, gpomdp-baseline)"
)]
pub struct ParseEstimatorError(pub String);

impl FromStr for Estimator {
    type Err = ParseEstimatorError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let key = s.trim().to_ascii_lowercase().replace('_', "-");
        Estimator::ALL
            .into_iter()
            .find(|e| {
                key == e.short_name()
                    || key == e.long_name()
                    || key == e.paper_label().to_ascii_lowercase()
            })
            .ok_or_else(|| ParseEstimatorError(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for e in Estimator::ALL {
            assert_eq!(e.to_string().parse::<Estimator>(), Ok(e));
            assert_eq!(e.long_name().parse::<Estimator>(), Ok(e));
            assert_eq!(e.paper_label().parse::<Estimator>(), Ok(e));
        }
        assert_eq!(
            "GPOMDP_Baseline".parse::<Estimator>(),
            Ok(Estimator::GpomdpBaseline)
        );
        assert!("natural".parse::<Estimator>().is_err());
        assert_eq!(Estimator::ReinforceBaseline.to_string(), "rb");
    }
}
