use rand::Rng;

use crate::{Dataset, DatasetBuilder, MdpError, Result, SizeLimit};

/// Whether an environment step ended the episode in a terminal state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transition {
    /// The episode continues from the next state.
    Continue,
    /// The next state is terminal (absorbing); the episode ends here.
    Terminal,
}

/// A Markov decision process without reward, `⟨S, A, P, γ, D⟩` (paper, "Preliminaries"), that
/// emits a vector of `q` reward features per step instead of a scalar reward.
///
/// Environments are stateless: the state is passed in and out explicitly, and every random draw
/// comes from the caller's RNG, so rollouts are reproducible and trivially parallel.
pub trait Environment {
    /// State dimension `n`.
    fn state_dim(&self) -> usize;
    /// Action dimension `m` (1 for a discrete action stored as an integral `f64`).
    fn action_dim(&self) -> usize;
    /// Number of reward features `q`.
    fn feature_dim(&self) -> usize;
    /// Draws an initial state `s_0 ~ D` into `state` (length `state_dim`).
    fn reset<R: Rng + ?Sized>(&self, rng: &mut R, state: &mut [f64]);
    /// Applies `action` in `state`: writes `φ(state, action)` into `features` (length `q`) and
    /// `s' ~ P(·|state, action)` into `next_state`.
    fn step<R: Rng + ?Sized>(
        &self,
        state: &[f64],
        action: &[f64],
        rng: &mut R,
        next_state: &mut [f64],
        features: &mut [f64],
    ) -> Transition;
}

/// Anything that can draw an action `a ~ π(·|s)`: the part of a policy a rollout needs.
pub trait ActionSampler {
    /// State dimension the policy expects.
    fn state_dim(&self) -> usize;
    /// Action dimension the policy produces.
    fn action_dim(&self) -> usize;
    /// Draws `a ~ π(·|state)` into `action` without allocating.
    fn sample_action<R: Rng + ?Sized>(&self, state: &[f64], rng: &mut R, action: &mut [f64]);
}

/// A map from a state-action pair to `dim()` features, e.g. reward features `φ(s, a)` or
/// Q-function features `ψ(s, a)`.
pub trait StateActionFeatures {
    /// Number of features.
    fn dim(&self) -> usize;
    /// Writes the features of `(state, action)` into `out` (length `dim()`).
    fn evaluate(&self, state: &[f64], action: &[f64], out: &mut [f64]);
}

/// Rolls out `policy` in `env` for `n_episodes` episodes of at most `horizon` steps each.
///
/// An episode ends early, flagged terminal, when the environment reports
/// [`Transition::Terminal`]; otherwise it is truncated at `horizon` and not terminal. Each step
/// records the pre-step state, the action and `φ(s_t, a_t)`. All randomness (initial states,
/// actions, transitions) is drawn from `rng` in that order, step by step.
///
/// The dataset's size is checked against the default [`SizeLimit`] before anything is
/// allocated ([`MdpError::TooLarge`]); [`rollout_with_limit`] takes another limit.
pub fn rollout<E, P, R>(
    env: &E,
    policy: &P,
    n_episodes: usize,
    horizon: usize,
    rng: &mut R,
) -> Result<Dataset<'static>>
where
    E: Environment + ?Sized,
    P: ActionSampler + ?Sized,
    R: Rng + ?Sized,
{
    rollout_with_limit(env, policy, n_episodes, horizon, rng, SizeLimit::default())
}

/// [`rollout`] with an explicit memory limit for the dataset
/// (`n_episodes · horizon · (n + m + q) · 8` bytes at most).
pub fn rollout_with_limit<E, P, R>(
    env: &E,
    policy: &P,
    n_episodes: usize,
    horizon: usize,
    rng: &mut R,
    limit: SizeLimit,
) -> Result<Dataset<'static>>
where
    E: Environment + ?Sized,
    P: ActionSampler + ?Sized,
    R: Rng + ?Sized,
{
    if n_episodes == 0 || horizon == 0 {
        return Err(MdpError::InvalidRollout(format!(
            "need at least one episode and one step (got {n_episodes} episodes, horizon {horizon})"
        )));
    }
    if policy.state_dim() != env.state_dim() || policy.action_dim() != env.action_dim() {
        return Err(MdpError::InvalidRollout(format!(
            "policy maps {}-D states to {}-D actions but the environment has {}-D states and {}-D actions",
            policy.state_dim(),
            policy.action_dim(),
            env.state_dim(),
            env.action_dim()
        )));
    }
    let (n, m, q) = (env.state_dim(), env.action_dim(), env.feature_dim());
    // Check the size before reserving: `n_episodes · horizon · (n + m + q)` values of 8 bytes
    // must not overflow nor exceed the limit (a reservation failure would abort the process).
    let per_step = n.saturating_add(m).saturating_add(q);
    limit.check(
        || format!("a rollout of {n_episodes} episodes x {horizon} steps x {per_step} values"),
        &[n_episodes, horizon, per_step],
        8,
    )?;
    let mut builder = DatasetBuilder::new(n, m, q);
    builder.reserve(n_episodes * horizon);
    let mut state = vec![0.0; n];
    let mut next = vec![0.0; n];
    let mut action = vec![0.0; m];
    let mut features = vec![0.0; q];
    for _ in 0..n_episodes {
        env.reset(rng, &mut state);
        let mut terminal = false;
        for _ in 0..horizon {
            policy.sample_action(&state, rng, &mut action);
            let outcome = env.step(&state, &action, rng, &mut next, &mut features);
            builder.push_step(&state, &action, &features)?;
            std::mem::swap(&mut state, &mut next);
            if outcome == Transition::Terminal {
                terminal = true;
                break;
            }
        }
        builder.end_episode(terminal)?;
    }
    builder.build()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;
    use rand::RngExt;

    /// A counter that moves by the action and terminates at 3; feature = position.
    struct Walk;
    impl Environment for Walk {
        fn state_dim(&self) -> usize {
            1
        }
        fn action_dim(&self) -> usize {
            1
        }
        fn feature_dim(&self) -> usize {
            1
        }
        fn reset<R: Rng + ?Sized>(&self, _rng: &mut R, state: &mut [f64]) {
            state[0] = 0.0;
        }
        fn step<R: Rng + ?Sized>(
            &self,
            state: &[f64],
            action: &[f64],
            _rng: &mut R,
            next: &mut [f64],
            features: &mut [f64],
        ) -> Transition {
            features[0] = state[0];
            next[0] = state[0] + action[0];
            if next[0] >= 3.0 {
                Transition::Terminal
            } else {
                Transition::Continue
            }
        }
    }

    /// Steps +1 with probability 1/2, else 0.
    struct Coin;
    impl ActionSampler for Coin {
        fn state_dim(&self) -> usize {
            1
        }
        fn action_dim(&self) -> usize {
            1
        }
        fn sample_action<R: Rng + ?Sized>(&self, _s: &[f64], rng: &mut R, a: &mut [f64]) {
            a[0] = if rng.random::<bool>() { 1.0 } else { 0.0 };
        }
    }

    #[test]
    fn rollout_records_pre_step_features_and_terminal_flags() {
        let d = rollout(&Walk, &Coin, 50, 5, &mut stream(1, 0)).unwrap();
        assert_eq!(d.n_episodes(), 50);
        for e in d.episodes() {
            let mut pos = 0.0;
            for t in 0..e.len() {
                assert_eq!(e.state(t), &[pos]);
                assert_eq!(e.features(t), &[pos]);
                pos += e.action(t)[0];
            }
            assert_eq!(e.is_terminal(), pos >= 3.0);
            assert!(e.is_terminal() || e.len() == 5);
        }
        // Some episodes terminate early, some are truncated: lengths vary.
        assert!(d.episodes().any(|e| e.is_terminal()));
        assert!(d.episodes().any(|e| !e.is_terminal()));
        assert_eq!(d, rollout(&Walk, &Coin, 50, 5, &mut stream(1, 0)).unwrap());
    }

    #[test]
    fn rollout_rejects_bad_arguments() {
        assert!(matches!(
            rollout(&Walk, &Coin, 0, 5, &mut stream(1, 0)),
            Err(MdpError::InvalidRollout(_))
        ));
    }

    #[test]
    fn rollout_refuses_sizes_that_overflow_or_exceed_the_limit_before_allocating() {
        // 2^64 - 1 episodes: the byte count overflows (this used to panic with "capacity
        // overflow" inside the reservation).
        let e = rollout(&Walk, &Coin, usize::MAX, 50, &mut stream(1, 0)).unwrap_err();
        assert!(
            matches!(&e, MdpError::TooLarge(t) if t.bytes.is_none()),
            "{e:?}"
        );
        // 10^12 episodes: no overflow, but far above the default limit.
        let e = rollout(&Walk, &Coin, 1_000_000_000_000, 50, &mut stream(1, 0)).unwrap_err();
        assert!(matches!(&e, MdpError::TooLarge(t) if t.bytes == Some(1_200_000_000_000_000)));
        assert!(e.to_string().contains("limit is 4.0 GiB"), "{e}");
        let small = SizeLimit::new(10 * 5 * 3 * 8);
        assert!(rollout_with_limit(&Walk, &Coin, 10, 5, &mut stream(1, 0), small).is_ok());
        assert!(rollout_with_limit(&Walk, &Coin, 11, 5, &mut stream(1, 0), small).is_err());
    }
}
