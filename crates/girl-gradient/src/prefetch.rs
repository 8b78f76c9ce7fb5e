//! [`Prefetcher`]: software prefetch of the next episode's data while the current one is
//! computed.
//!
//! The estimators' traversals read each episode's states, actions and reward features once,
//! from arrays larger than the last-level cache (24 MB for 1000 × 50 steps in 20-D). The
//! hardware prefetchers follow each stream, but not far enough ahead to hide memory behind the
//! per-episode arithmetic (faer's products in GB's blocked kernels and in G's), so the first
//! loads of every episode stall. Asking for the next episode one step row at a time, as the
//! current episode's steps are computed, overlaps the two (docs/performance.md). R, RB, eNAC
//! and GB's lane kernels (d, q ≤ 8) do little per step, the hardware keeps up with them, and
//! there even a disabled prefetch check cost 7 % (5-D GB). A prefetch is a hint: it never
//! changes a result.

use std::ops::Range;

use girl_mdp::{Dataset, Episode};

/// `f64` values per cache line on the CPUs we target (64-byte lines).
#[cfg(target_arch = "x86_64")]
const CACHE_LINE_VALUES: usize = 64 / std::mem::size_of::<f64>();

/// Datasets whose states, actions and reward features take fewer bytes are not prefetched:
/// they stay in the last-level cache between calls (16 MiB, half a large L3), where the
/// prefetch instructions would only cost.
const PREFETCH_MIN_BYTES: usize = 16 << 20;

/// Issues prefetches where the CPU has an instruction for it (x86-64 with SSE, detected once
/// per call) and the dataset is larger than [`PREFETCH_MIN_BYTES`]; nothing otherwise.
#[derive(Clone, Copy)]
pub(crate) struct Prefetcher {
    /// When prefetching: the instruction set's token and the values per step of the states,
    /// actions and reward features.
    #[cfg(target_arch = "x86_64")]
    active: Option<(pulp::core_arch::x86::Sse, [usize; 3])>,
}

impl Prefetcher {
    pub(crate) fn new(data: &Dataset) -> Self {
        Self::from_bytes(data, PREFETCH_MIN_BYTES)
    }

    /// Prefetching when `data`'s arrays take at least `min_bytes`.
    fn from_bytes(data: &Dataset, min_bytes: usize) -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            let values = data.states().len() + data.actions().len() + data.features().len();
            let large = values.saturating_mul(std::mem::size_of::<f64>()) >= min_bytes;
            let widths = [data.state_dim(), data.action_dim(), data.feature_dim()];
            let sse = pulp::core_arch::x86::Sse::try_new().filter(|_| large);
            Self {
                active: sse.map(|sse| (sse, widths)),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = (data, min_bytes);
            Self {}
        }
    }

    /// Episode `i + 1` when it is in `episodes` and prefetching is on: the one to ask for while
    /// `i` is computed (`None` otherwise, so that an inactive prefetcher costs one test per step).
    #[inline(always)]
    pub(crate) fn next<'a>(
        &self,
        data: &'a Dataset<'a>,
        i: usize,
        episodes: &Range<usize>,
    ) -> Option<Episode<'a>> {
        #[cfg(target_arch = "x86_64")]
        if self.active.is_some() && i + 1 < episodes.end {
            return Some(data.episode(i + 1));
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = (data, i, episodes);
        None
    }

    /// Prefetches row `t` of `episode`'s states, actions and reward features (nothing past its
    /// end): every cache line the row touches ([`for_each_row_target`]). Called at step `t` of
    /// the current episode with the next one, it brings that one in a row per step.
    #[inline(always)]
    pub(crate) fn row(&self, episode: Option<&Episode<'_>>, t: usize) {
        #[cfg(target_arch = "x86_64")]
        if let (Some((sse, widths)), Some(ep)) = (self.active, episode) {
            let arrays = [ep.states(), ep.actions(), ep.all_features()];
            for_each_row_target(arrays, widths, t, |value| {
                let at = std::ptr::from_ref(value).cast();
                sse._mm_prefetch::<{ core::arch::x86_64::_MM_HINT_T0 }>(at);
            });
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = (episode, t);
    }
}

/// Calls `target` with the values whose addresses [`Prefetcher::row`] asks for: in each array
/// (rows of `widths` values), the first value of every cache-line-sized piece of row `t` and
/// the row's last value. Consecutive targets are at most a line apart and the last one ends
/// the row, so every line the row touches is asked for, whatever the row's alignment.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn for_each_row_target(
    arrays: [&[f64]; 3],
    widths: [usize; 3],
    t: usize,
    mut target: impl FnMut(&f64),
) {
    for (values, width) in arrays.into_iter().zip(widths) {
        let Some(row) = values.get(t * width..(t + 1) * width) else {
            continue;
        };
        for line in row.chunks(CACHE_LINE_VALUES) {
            target(&line[0]);
        }
        if let Some(last) = row.last() {
            target(last);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use girl_mdp::DatasetBuilder;

    /// Episodes of 3, 1 and 2 steps; rows of 20 state values (across three or four cache lines),
    /// 1 action value and 3 features.
    fn dataset() -> Dataset<'static> {
        let mut b = DatasetBuilder::new(20, 1, 3);
        for len in [3, 1, 2] {
            for t in 0..len {
                b.push_step(&[t as f64; 20], &[1.0], &[0.5; 3]).unwrap();
            }
            b.end_episode(false).unwrap();
        }
        b.build().unwrap()
    }

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn small_datasets_are_not_prefetched() {
        let data = dataset();
        assert!(Prefetcher::new(&data).active.is_none());
        let widths = Prefetcher::from_bytes(&data, 0).active.map(|(_, w)| w);
        let available = pulp::core_arch::x86::Sse::is_available();
        assert_eq!(widths, available.then_some([20, 1, 3]));
    }

    /// The next episode is lent within the range only, and only when prefetching.
    #[test]
    fn the_next_episode_stays_in_the_range() {
        let data = dataset();
        assert!(Prefetcher::new(&data).next(&data, 0, &(0..3)).is_none());
        let on = Prefetcher::from_bytes(&data, 0);
        let lengths: Vec<Option<usize>> = (0..3)
            .map(|i| on.next(&data, i, &(0..2)).map(|e| e.len()))
            .collect();
        #[cfg(target_arch = "x86_64")]
        if pulp::core_arch::x86::Sse::is_available() {
            // Episodes of 3, 1 and 2 steps: after 0 comes the 1-step one; 1 ends the range.
            assert_eq!(lengths, [Some(1), None, None]);
            return;
        }
        assert_eq!(lengths, [None, None, None]);
    }

    /// The addresses asked for cover exactly the 64-byte lines each row's bytes span, for rows
    /// within and past each episode's end (none past it), rows of 20 values across lines, of 3
    /// and of 1 value; the lines are computed from the rows' addresses, not by the code under
    /// test.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn every_line_of_a_row_is_asked_for() {
        use std::collections::BTreeSet;
        let data = dataset();
        let widths = [data.state_dim(), data.action_dim(), data.feature_dim()];
        let line = |v: &f64| std::ptr::from_ref(v) as usize / 64;
        for i in 0..data.n_episodes() {
            let ep = data.episode(i);
            let arrays = [ep.states(), ep.actions(), ep.all_features()];
            for t in 0..5 {
                let mut asked = BTreeSet::new();
                for_each_row_target(arrays, widths, t, |v| {
                    asked.insert(line(v));
                });
                let mut spanned = BTreeSet::new();
                if t < ep.len() {
                    for (values, w) in arrays.into_iter().zip(widths) {
                        let row = &values[t * w..(t + 1) * w];
                        let end = std::ptr::from_ref(&row[w - 1]) as usize + 7;
                        spanned.extend(line(&row[0])..=end / 64);
                    }
                }
                assert_eq!(asked, spanned, "episode {i}, step {t}");
            }
        }
        // And the prefetching itself runs over the same rows, and with no episode, unharmed.
        let prefetcher = Prefetcher::from_bytes(&data, 0);
        for t in 0..5 {
            prefetcher.row(Some(&data.episode(0)), t);
        }
        prefetcher.row(None, 0);
    }
}
