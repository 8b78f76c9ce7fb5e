use std::borrow::Cow;

use crate::{FeatureSummary, Field, MdpError, Result};

/// A set of episodes stored column-wise.
///
/// All steps of all episodes are concatenated: `states` holds `total_steps × state_dim` values
/// (step-major: the state of global step `k` is `states[k·n .. (k+1)·n]`), likewise `actions`
/// (`× action_dim`) and `features` (`× feature_dim`, the reward features `φ(s_t, a_t)` on the
/// pre-step state). Episode `i` covers global steps `offsets[i] .. offsets[i+1]`; `terminal[i]`
/// says whether it ended in a terminal state (as opposed to being truncated).
///
/// Invariants, checked by [`Dataset::new`] and [`Dataset::borrowed`]: at least one episode,
/// every episode non-empty, positive dimensions, array lengths consistent with the offsets,
/// every value finite. Episodes may have different lengths. Discrete actions are stored as
/// integral `f64` in a one-dimensional action.
///
/// The three value arrays are either owned (`Dataset<'static>`, from [`Dataset::new`], the file
/// readers and the simulators) or borrowed from the caller for `'a` ([`Dataset::borrowed`]:
/// e.g. NumPy buffers read in place by the Python bindings, no copy);
/// [`into_owned`](Dataset::into_owned) copies a borrowed one. Both read the same way.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset<'a> {
    state_dim: usize,
    action_dim: usize,
    feature_dim: usize,
    states: Cow<'a, [f64]>,
    actions: Cow<'a, [f64]>,
    features: Cow<'a, [f64]>,
    offsets: Vec<usize>,
    terminal: Vec<bool>,
    /// Computed from `features` when the dataset is built.
    feature_summary: FeatureSummary,
}

/// A borrowed view of one episode of a [`Dataset`].
#[derive(Debug, Clone, Copy)]
pub struct Episode<'a> {
    state_dim: usize,
    action_dim: usize,
    feature_dim: usize,
    states: &'a [f64],
    actions: &'a [f64],
    features: &'a [f64],
    terminal: bool,
}

impl<'a> Episode<'a> {
    /// Number of steps `T_i`.
    #[inline]
    pub fn len(&self) -> usize {
        self.states.len() / self.state_dim
    }

    /// Always false: episodes are non-empty by construction.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// State `s_t`.
    #[inline]
    pub fn state(&self, t: usize) -> &'a [f64] {
        &self.states[t * self.state_dim..(t + 1) * self.state_dim]
    }

    /// Action `a_t`.
    #[inline]
    pub fn action(&self, t: usize) -> &'a [f64] {
        &self.actions[t * self.action_dim..(t + 1) * self.action_dim]
    }

    /// Reward features `φ(s_t, a_t)`.
    #[inline]
    pub fn features(&self, t: usize) -> &'a [f64] {
        &self.features[t * self.feature_dim..(t + 1) * self.feature_dim]
    }

    /// All states of the episode, step-major.
    #[inline]
    pub fn states(&self) -> &'a [f64] {
        self.states
    }

    /// All actions of the episode, step-major.
    #[inline]
    pub fn actions(&self) -> &'a [f64] {
        self.actions
    }

    /// All reward features of the episode, step-major.
    #[inline]
    pub fn all_features(&self) -> &'a [f64] {
        self.features
    }

    /// Whether the episode ended in a terminal state.
    #[inline]
    pub fn is_terminal(&self) -> bool {
        self.terminal
    }
}

/// The first non-finite entry of `values` (`dim` per step), named by episode, step and
/// component. Blocks are scanned with a branch-free OR (vectorized), the entry located only in
/// a block that has one.
fn check_finite(field: Field, values: &[f64], dim: usize, offsets: &[usize]) -> Result<()> {
    const BLOCK: usize = 1024;
    let Some(block) = values
        .chunks(BLOCK)
        .position(|c| c.iter().fold(false, |bad, v| bad | !v.is_finite()))
    else {
        return Ok(());
    };
    let k = block * BLOCK
        + values[block * BLOCK..]
            .iter()
            .position(|v| !v.is_finite())
            .unwrap_or(0);
    let global_step = k / dim;
    // offsets is sorted: the episode is the last offset <= global_step.
    let episode = offsets.partition_point(|&o| o <= global_step) - 1;
    Err(MdpError::NonFinite {
        field,
        episode,
        step: global_step - offsets[episode],
        component: k % dim,
        value: values[k],
    })
}

impl Dataset<'static> {
    /// Builds a dataset from concatenated arrays, validating every invariant listed on
    /// [`Dataset`]. `offsets` has `N + 1` entries, `offsets[0] = 0`, strictly increasing,
    /// `offsets[N] = total_steps`; `terminal` has `N` entries.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        state_dim: usize,
        action_dim: usize,
        feature_dim: usize,
        states: Vec<f64>,
        actions: Vec<f64>,
        features: Vec<f64>,
        offsets: Vec<usize>,
        terminal: Vec<bool>,
    ) -> Result<Self> {
        Dataset::from_cow(
            state_dim,
            action_dim,
            feature_dim,
            states.into(),
            actions.into(),
            features.into(),
            offsets,
            terminal,
        )
    }
}

impl<'a> Dataset<'a> {
    /// [`Dataset::new`] over the caller's `states`, `actions` and `features`, borrowed for `'a`
    /// instead of moved (no copy; the same checks and errors). `offsets` and `terminal` are
    /// small and owned.
    ///
    /// ```
    /// use girl_mdp::Dataset;
    /// let (states, actions, features) = ([0.0, 1.0, 2.0], [0.5, 0.5, 0.5], [1.0, 1.0, 0.0]);
    /// let data = Dataset::borrowed(1, 1, 1, &states, &actions, &features, vec![0, 2, 3], vec![false; 2])?;
    /// assert_eq!(data.episode(1).state(0), &[2.0]);
    /// assert!(std::ptr::eq(data.states(), &states[..]));
    /// let owned: Dataset<'static> = data.clone().into_owned();
    /// assert_eq!(owned, data);
    /// # Ok::<(), girl_mdp::MdpError>(())
    /// ```
    #[allow(clippy::too_many_arguments)]
    pub fn borrowed(
        state_dim: usize,
        action_dim: usize,
        feature_dim: usize,
        states: &'a [f64],
        actions: &'a [f64],
        features: &'a [f64],
        offsets: Vec<usize>,
        terminal: Vec<bool>,
    ) -> Result<Self> {
        Dataset::from_cow(
            state_dim,
            action_dim,
            feature_dim,
            states.into(),
            actions.into(),
            features.into(),
            offsets,
            terminal,
        )
    }

    /// The same dataset owning its values (a borrowed one is copied, an owned one moved).
    pub fn into_owned(self) -> Dataset<'static> {
        Dataset {
            state_dim: self.state_dim,
            action_dim: self.action_dim,
            feature_dim: self.feature_dim,
            states: Cow::Owned(self.states.into_owned()),
            actions: Cow::Owned(self.actions.into_owned()),
            features: Cow::Owned(self.features.into_owned()),
            offsets: self.offsets,
            terminal: self.terminal,
            feature_summary: self.feature_summary,
        }
    }

    /// Whether the values are borrowed ([`Dataset::borrowed`]) rather than owned.
    pub fn is_borrowed(&self) -> bool {
        matches!(self.states, Cow::Borrowed(_))
    }

    /// [`Dataset::new`] with each of `states`, `actions` and `features` owned or borrowed
    /// (what [`formats::dataset_from_arrays`](crate::formats::dataset_from_arrays) hands over).
    #[allow(clippy::too_many_arguments)]
    pub fn from_cow(
        state_dim: usize,
        action_dim: usize,
        feature_dim: usize,
        states: Cow<'a, [f64]>,
        actions: Cow<'a, [f64]>,
        features: Cow<'a, [f64]>,
        offsets: Vec<usize>,
        terminal: Vec<bool>,
    ) -> Result<Self> {
        for (field, dim) in [
            (Field::State, state_dim),
            (Field::Action, action_dim),
            (Field::Feature, feature_dim),
        ] {
            if dim == 0 {
                return Err(MdpError::ZeroDimension { field });
            }
        }
        if offsets.len() < 2 {
            return Err(MdpError::EmptyDataset);
        }
        if offsets[0] != 0 {
            return Err(MdpError::InvalidOffsets {
                reason: format!("the first offset is {}, expected 0", offsets[0]),
            });
        }
        for (i, w) in offsets.windows(2).enumerate() {
            if w[1] <= w[0] {
                return Err(MdpError::EmptyEpisode { episode: i });
            }
        }
        let n_episodes = offsets.len() - 1;
        let total = offsets[n_episodes];
        for (field, values, dim) in [
            (Field::State, &*states, state_dim),
            (Field::Action, &*actions, action_dim),
            (Field::Feature, &*features, feature_dim),
        ] {
            if values.len() != total * dim {
                return Err(MdpError::ArrayLength {
                    field,
                    expected: total * dim,
                    found: values.len(),
                });
            }
        }
        if terminal.len() != n_episodes {
            return Err(MdpError::TerminalFlags {
                expected: n_episodes,
                found: terminal.len(),
            });
        }
        check_finite(Field::State, &states, state_dim, &offsets)?;
        check_finite(Field::Action, &actions, action_dim, &offsets)?;
        // The features' finiteness check is their summary's pass: a non-finite entry makes a
        // sum non-finite, and only then are they scanned for it.
        let feature_summary = FeatureSummary::of(&features, feature_dim);
        if !feature_summary.sums_are_finite() {
            check_finite(Field::Feature, &features, feature_dim, &offsets)?;
        }
        Ok(Self {
            state_dim,
            action_dim,
            feature_dim,
            states,
            actions,
            features,
            offsets,
            terminal,
            feature_summary,
        })
    }

    /// State dimension `n`.
    #[inline]
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }

    /// Action dimension `m` (1 for discrete actions).
    #[inline]
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// Number of reward features `q`.
    #[inline]
    pub fn feature_dim(&self) -> usize {
        self.feature_dim
    }

    /// Number of episodes `N`.
    #[inline]
    pub fn n_episodes(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Total number of steps `Σ_i T_i`.
    #[inline]
    pub fn total_steps(&self) -> usize {
        self.offsets[self.n_episodes()]
    }

    /// Length of the longest episode.
    pub fn max_episode_len(&self) -> usize {
        self.offsets
            .windows(2)
            .map(|w| w[1] - w[0])
            .max()
            .unwrap_or(0)
    }

    /// Episode offsets (`N + 1` entries).
    #[inline]
    pub fn offsets(&self) -> &[usize] {
        &self.offsets
    }

    /// Terminal flag of each episode.
    #[inline]
    pub fn terminal(&self) -> &[bool] {
        &self.terminal
    }

    /// All states, step-major (`total_steps × state_dim`).
    #[inline]
    pub fn states(&self) -> &[f64] {
        &self.states
    }

    /// All actions, step-major (`total_steps × action_dim`).
    #[inline]
    pub fn actions(&self) -> &[f64] {
        &self.actions
    }

    /// All reward features, step-major (`total_steps × feature_dim`).
    #[inline]
    pub fn features(&self) -> &[f64] {
        &self.features
    }

    /// Per-feature `max |φ_r|`, spread around the first step and `Σ φ_r²` over all steps,
    /// computed when the dataset was built ([`FeatureSummary`]).
    pub fn feature_summary(&self) -> &FeatureSummary {
        &self.feature_summary
    }

    /// Episode `i` (panics if `i >= n_episodes()`, like slice indexing).
    #[inline]
    pub fn episode(&self, i: usize) -> Episode<'_> {
        let (a, b) = (self.offsets[i], self.offsets[i + 1]);
        Episode {
            state_dim: self.state_dim,
            action_dim: self.action_dim,
            feature_dim: self.feature_dim,
            states: &self.states[a * self.state_dim..b * self.state_dim],
            actions: &self.actions[a * self.action_dim..b * self.action_dim],
            features: &self.features[a * self.feature_dim..b * self.feature_dim],
            terminal: self.terminal[i],
        }
    }

    /// Iterator over the episodes in order.
    pub fn episodes(&self) -> impl ExactSizeIterator<Item = Episode<'_>> + '_ {
        (0..self.n_episodes()).map(move |i| self.episode(i))
    }

    /// The first `n` episodes as a new dataset (used for the paper's "prefixes of one large
    /// dataset" protocol). Errors if `n` is 0 or larger than `n_episodes()`.
    pub fn prefix(&self, n: usize) -> Result<Dataset<'static>> {
        if n == 0 {
            return Err(MdpError::EmptyDataset);
        }
        if n > self.n_episodes() {
            return Err(MdpError::NotEnoughEpisodes {
                requested: n,
                available: self.n_episodes(),
            });
        }
        let steps = self.offsets[n];
        Ok(Dataset {
            state_dim: self.state_dim,
            action_dim: self.action_dim,
            feature_dim: self.feature_dim,
            states: self.states[..steps * self.state_dim].to_vec().into(),
            actions: self.actions[..steps * self.action_dim].to_vec().into(),
            features: self.features[..steps * self.feature_dim].to_vec().into(),
            offsets: self.offsets[..=n].to_vec(),
            terminal: self.terminal[..n].to_vec(),
            feature_summary: FeatureSummary::of(
                &self.features[..steps * self.feature_dim],
                self.feature_dim,
            ),
        })
    }

    /// The same episodes with the reward features replaced by `features`
    /// (`total_steps × feature_dim` values, validated like [`Dataset::new`]).
    pub fn with_features(
        &self,
        feature_dim: usize,
        features: Vec<f64>,
    ) -> Result<Dataset<'static>> {
        Dataset::new(
            self.state_dim,
            self.action_dim,
            feature_dim,
            self.states.to_vec(),
            self.actions.to_vec(),
            features,
            self.offsets.clone(),
            self.terminal.clone(),
        )
    }
}

/// Incremental construction of a [`Dataset`], one step at a time.
///
/// Each pushed slice is checked for length and finiteness immediately, so the error names the
/// episode and step where it happened.
#[derive(Debug, Clone)]
pub struct DatasetBuilder {
    state_dim: usize,
    action_dim: usize,
    feature_dim: usize,
    states: Vec<f64>,
    actions: Vec<f64>,
    features: Vec<f64>,
    offsets: Vec<usize>,
    terminal: Vec<bool>,
}

impl DatasetBuilder {
    /// A builder for datasets with the given dimensions.
    pub fn new(state_dim: usize, action_dim: usize, feature_dim: usize) -> Self {
        Self {
            state_dim,
            action_dim,
            feature_dim,
            states: Vec::new(),
            actions: Vec::new(),
            features: Vec::new(),
            offsets: vec![0],
            terminal: Vec::new(),
        }
    }

    /// Reserves room for `steps` more steps.
    pub fn reserve(&mut self, steps: usize) {
        self.states.reserve(steps * self.state_dim);
        self.actions.reserve(steps * self.action_dim);
        self.features.reserve(steps * self.feature_dim);
    }

    fn current_step(&self) -> usize {
        self.states.len() / self.state_dim.max(1) - self.offsets[self.offsets.len() - 1]
    }

    /// Appends one step to the current episode.
    pub fn push_step(&mut self, state: &[f64], action: &[f64], features: &[f64]) -> Result<()> {
        let episode = self.offsets.len() - 1;
        let step = self.current_step();
        for (field, values, dim) in [
            (Field::State, state, self.state_dim),
            (Field::Action, action, self.action_dim),
            (Field::Feature, features, self.feature_dim),
        ] {
            if values.len() != dim {
                return Err(MdpError::StepDimension {
                    field,
                    episode,
                    step,
                    expected: dim,
                    found: values.len(),
                });
            }
            if let Some(component) = values.iter().position(|v| !v.is_finite()) {
                return Err(MdpError::NonFinite {
                    field,
                    episode,
                    step,
                    component,
                    value: values[component],
                });
            }
        }
        self.states.extend_from_slice(state);
        self.actions.extend_from_slice(action);
        self.features.extend_from_slice(features);
        Ok(())
    }

    /// Closes the current episode; `terminal` says whether it ended in a terminal state.
    pub fn end_episode(&mut self, terminal: bool) -> Result<()> {
        let steps = self.states.len() / self.state_dim.max(1);
        if steps == self.offsets[self.offsets.len() - 1] {
            return Err(MdpError::EmptyEpisode {
                episode: self.offsets.len() - 1,
            });
        }
        self.offsets.push(steps);
        self.terminal.push(terminal);
        Ok(())
    }

    /// Number of closed episodes so far.
    pub fn n_episodes(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Validates and returns the dataset. Steps pushed after the last `end_episode` are an error.
    pub fn build(self) -> Result<Dataset<'static>> {
        let steps = self.states.len() / self.state_dim.max(1);
        if steps != self.offsets[self.offsets.len() - 1] {
            return Err(MdpError::InvalidOffsets {
                reason: format!(
                    "episode {} was started but not ended with end_episode",
                    self.offsets.len() - 1
                ),
            });
        }
        Dataset::new(
            self.state_dim,
            self.action_dim,
            self.feature_dim,
            self.states,
            self.actions,
            self.features,
            self.offsets,
            self.terminal,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_episodes() -> Dataset<'static> {
        // Episode 0: 2 steps, episode 1: 3 steps; n = 2, m = 1, q = 2.
        Dataset::new(
            2,
            1,
            2,
            (0..10).map(f64::from).collect(),
            (0..5).map(f64::from).collect(),
            (0..10).map(|k| -f64::from(k)).collect(),
            vec![0, 2, 5],
            vec![false, true],
        )
        .unwrap()
    }

    #[test]
    fn accessors_slice_the_right_steps() {
        let d = two_episodes();
        assert_eq!(d.n_episodes(), 2);
        assert_eq!(d.total_steps(), 5);
        assert_eq!(d.max_episode_len(), 3);
        let e = d.episode(1);
        assert_eq!(e.len(), 3);
        assert_eq!(e.state(0), &[4.0, 5.0]);
        assert_eq!(e.action(2), &[4.0]);
        assert_eq!(e.features(1), &[-6.0, -7.0]);
        assert!(e.is_terminal());
        assert!(!d.episode(0).is_terminal());
    }

    #[test]
    fn non_finite_values_name_episode_step_and_component() {
        let mut features: Vec<f64> = (0..10).map(f64::from).collect();
        features[7] = f64::NAN; // global step 3 = episode 1, step 1, component 1
        let err = Dataset::new(
            2,
            1,
            2,
            vec![0.0; 10],
            vec![0.0; 5],
            features,
            vec![0, 2, 5],
            vec![false, false],
        )
        .unwrap_err();
        match err {
            MdpError::NonFinite {
                field: Field::Feature,
                episode: 1,
                step: 1,
                component: 1,
                value,
            } => assert!(value.is_nan()),
            other => panic!("unexpected {other:?}"),
        }
    }

    /// The blocked scan finds the first non-finite value anywhere: in the first block, past a
    /// block boundary, in the last partial block; a borrowed dataset reports the same error.
    /// The features' finiteness check is their summary's pass: an infinity anywhere (here in
    /// the first step, the reference of the spread) is found and named, and finite features
    /// whose squares overflow the sum (|φ| = 1e200) are accepted.
    #[test]
    fn feature_check_by_summary_finds_infinities_and_accepts_overflowing_squares() {
        let build = |features: Vec<f64>| {
            Dataset::new(
                1,
                1,
                2,
                vec![0.0; 3],
                vec![0.0; 3],
                features,
                vec![0, 3],
                vec![false],
            )
        };
        match build(vec![f64::NEG_INFINITY, 1.0, 2.0, 3.0, 4.0, 5.0]).unwrap_err() {
            MdpError::NonFinite {
                field: Field::Feature,
                episode: 0,
                step: 0,
                component: 0,
                value,
            } => assert_eq!(value, f64::NEG_INFINITY),
            other => panic!("unexpected {other:?}"),
        }
        let data = build(vec![1e200, 1.0, -1e200, 2.0, 3e200, 3.0]).unwrap();
        let summary = data.feature_summary();
        assert_eq!(summary.max_abs(), &[3e200, 3.0]);
        assert_eq!(summary.spread(), &[2e200, 2.0]);
        assert_eq!(summary.sum_sq()[0], f64::INFINITY);
        assert_eq!(summary.sum_sq()[1], 14.0);
    }

    #[test]
    fn non_finite_values_are_found_past_block_boundaries() {
        let total = 3000; // three blocks of 1024 values and a partial one at dim 1
        for (k, bad) in [
            (0, f64::NAN),
            (1023, f64::INFINITY),
            (1024, f64::NAN),
            (2999, f64::NEG_INFINITY),
        ] {
            let mut states = vec![0.5; total];
            states[k] = bad;
            if k + 7 < total {
                states[k + 7] = f64::NAN; // a later one is not the one named
            }
            let (actions, features) = (vec![0.0; total], vec![0.0; total]);
            let offsets = vec![0, 1000, total];
            let owned = Dataset::new(
                1,
                1,
                1,
                states.clone(),
                actions.clone(),
                features.clone(),
                offsets.clone(),
                vec![false; 2],
            )
            .unwrap_err();
            let borrowed = Dataset::borrowed(
                1,
                1,
                1,
                &states,
                &actions,
                &features,
                offsets,
                vec![false; 2],
            )
            .unwrap_err();
            assert_eq!(owned.to_string(), borrowed.to_string());
            let (episode, step) = if k < 1000 { (0, k) } else { (1, k - 1000) };
            assert!(
                matches!(owned, MdpError::NonFinite { field: Field::State, episode: e, step: t, component: 0, .. } if e == episode && t == step),
                "{k}: {owned:?}"
            );
        }
    }

    #[test]
    fn a_borrowed_dataset_reads_as_the_owned_one() {
        let owned = two_episodes();
        let borrowed = Dataset::borrowed(
            2,
            1,
            2,
            owned.states(),
            owned.actions(),
            owned.features(),
            owned.offsets().to_vec(),
            owned.terminal().to_vec(),
        )
        .unwrap();
        assert!(borrowed.is_borrowed() && !owned.is_borrowed());
        assert!(std::ptr::eq(borrowed.features(), owned.features()));
        assert_eq!(borrowed, owned);
        assert_eq!(
            borrowed.episode(1).features(2),
            owned.episode(1).features(2)
        );
        assert_eq!(borrowed.prefix(1).unwrap(), owned.prefix(1).unwrap());
        let copied = borrowed.into_owned();
        assert!(!copied.is_borrowed());
        assert_eq!(copied, owned);
    }

    #[test]
    fn structural_errors_are_typed() {
        let make = |offsets: Vec<usize>, terminal: Vec<bool>, states: usize| {
            Dataset::new(
                1,
                1,
                1,
                vec![0.0; states],
                vec![0.0; 3],
                vec![0.0; 3],
                offsets,
                terminal,
            )
        };
        assert_eq!(make(vec![0], vec![], 3), Err(MdpError::EmptyDataset));
        assert_eq!(
            make(vec![0, 1, 1, 3], vec![false; 3], 3),
            Err(MdpError::EmptyEpisode { episode: 1 })
        );
        assert!(matches!(
            make(vec![0, 3], vec![false], 4),
            Err(MdpError::ArrayLength {
                field: Field::State,
                expected: 3,
                found: 4
            })
        ));
        assert!(matches!(
            make(vec![0, 3], vec![], 3),
            Err(MdpError::TerminalFlags { .. })
        ));
        assert!(matches!(
            make(vec![1, 3], vec![false], 3),
            Err(MdpError::InvalidOffsets { .. })
        ));
    }

    #[test]
    fn builder_matches_constructor_and_checks_each_step() {
        let reference = two_episodes();
        let mut b = DatasetBuilder::new(2, 1, 2);
        for i in 0..reference.n_episodes() {
            let e = reference.episode(i);
            for t in 0..e.len() {
                b.push_step(e.state(t), e.action(t), e.features(t)).unwrap();
            }
            b.end_episode(e.is_terminal()).unwrap();
        }
        assert_eq!(b.build().unwrap(), reference);

        let mut b = DatasetBuilder::new(2, 1, 2);
        b.push_step(&[0.0, 0.0], &[0.0], &[0.0, 0.0]).unwrap();
        assert_eq!(
            b.push_step(&[0.0], &[0.0], &[0.0, 0.0]),
            Err(MdpError::StepDimension {
                field: Field::State,
                episode: 0,
                step: 1,
                expected: 2,
                found: 1
            })
        );
        assert!(matches!(
            b.push_step(&[0.0, 0.0], &[f64::INFINITY], &[0.0, 0.0]),
            Err(MdpError::NonFinite {
                field: Field::Action,
                step: 1,
                ..
            })
        ));
        b.end_episode(false).unwrap();
        assert_eq!(
            b.end_episode(false),
            Err(MdpError::EmptyEpisode { episode: 1 })
        );
    }

    #[test]
    fn prefix_keeps_the_first_episodes() {
        let d = two_episodes();
        let p = d.prefix(1).unwrap();
        assert_eq!(p.n_episodes(), 1);
        assert_eq!(p.total_steps(), 2);
        assert_eq!(p.episode(0).state(1), d.episode(0).state(1));
        assert!(matches!(
            d.prefix(3),
            Err(MdpError::NotEnoughEpisodes { .. })
        ));
        assert_eq!(d.prefix(2).unwrap(), d);
    }
}
