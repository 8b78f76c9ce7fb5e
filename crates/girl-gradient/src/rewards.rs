use girl_mdp::{Dataset, Episode};

use crate::{GradientError, Result};

/// A source of `q` per-step rewards for the estimators: `out[r] = φ_r(s_t, a_t)`.
///
/// The dataset's own reward features ([`DatasetFeatures`]) are the default source; GIRL with a
/// reward non-linear in its parameters `R(s, a; ω)` supplies its own implementation (e.g. the
/// reward itself, `q = 1`, or its derivatives in ω). The estimators are linear in the reward,
/// so the Jacobian column `r` is the policy gradient for the reward `out[r]`.
///
/// Implementations are called once per step and must not allocate. `Sync`, because the
/// estimators process chunks of episodes on several threads at once.
pub trait StepRewards: Sync {
    /// Number of rewards per step `q`.
    fn dim(&self) -> usize;

    /// Writes the `q` rewards of step `t` of `episode` into `out` (length [`dim`](Self::dim)).
    fn rewards(&self, episode: &Episode<'_>, t: usize, out: &mut [f64]);

    /// The rewards of step `t` as a slice borrowed from the episode, for sources that store them
    /// there (length [`dim`](Self::dim)); the estimators then skip the copy through
    /// [`rewards`](Self::rewards). The default, `None`, means "call `rewards`".
    #[inline]
    fn lend_rewards<'a>(&self, episode: &Episode<'a>, t: usize) -> Option<&'a [f64]> {
        let _ = (episode, t);
        None
    }

    /// Checks, once per estimator call, that this source can produce rewards for `data`'s
    /// episodes (e.g. matching state dimensions). The default accepts any dataset.
    fn check_dataset(&self, data: &Dataset) -> Result<()> {
        let _ = data;
        Ok(())
    }
}

impl<T: StepRewards + ?Sized> StepRewards for &T {
    fn dim(&self) -> usize {
        (**self).dim()
    }

    #[inline]
    fn rewards(&self, episode: &Episode<'_>, t: usize, out: &mut [f64]) {
        (**self).rewards(episode, t, out);
    }

    #[inline]
    fn lend_rewards<'a>(&self, episode: &Episode<'a>, t: usize) -> Option<&'a [f64]> {
        (**self).lend_rewards(episode, t)
    }

    fn check_dataset(&self, data: &Dataset) -> Result<()> {
        (**self).check_dataset(data)
    }
}

/// The dataset's stored reward features `φ(s_t, a_t)` ([`Episode::features`]) as the rewards:
/// the source behind [`jacobian`](crate::jacobian) and [`estimate`](crate::estimate).
///
/// It carries the feature dimension `q` so that [`StepRewards::dim`] is meaningful; build it
/// with [`DatasetFeatures::of`]. Using it on a dataset with another feature dimension is a
/// [`GradientError::DimensionMismatch`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DatasetFeatures {
    dim: usize,
}

impl DatasetFeatures {
    /// The reward features of `data` (`q = data.feature_dim()`).
    pub fn of(data: &Dataset) -> Self {
        Self {
            dim: data.feature_dim(),
        }
    }

    /// Reward features of any dataset with `feature_dim` features.
    pub fn new(feature_dim: usize) -> Self {
        Self { dim: feature_dim }
    }
}

impl StepRewards for DatasetFeatures {
    fn dim(&self) -> usize {
        self.dim
    }

    #[inline]
    fn rewards(&self, episode: &Episode<'_>, t: usize, out: &mut [f64]) {
        out.copy_from_slice(episode.features(t));
    }

    #[inline]
    fn lend_rewards<'a>(&self, episode: &Episode<'a>, t: usize) -> Option<&'a [f64]> {
        Some(episode.features(t))
    }

    fn check_dataset(&self, data: &Dataset) -> Result<()> {
        if data.feature_dim() != self.dim {
            return Err(GradientError::DimensionMismatch {
                what: "reward feature dimension",
                expected: data.feature_dim(),
                found: self.dim,
            });
        }
        Ok(())
    }
}
