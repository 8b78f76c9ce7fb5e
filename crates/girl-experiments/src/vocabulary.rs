//! The vocabulary the experiments share: cell seeds, expert weights, the IRL algorithms and how
//! each is run on an estimated Jacobian, estimator names in result files, and the colour and
//! panel letter of a plotted estimator or dimension.
//!
//! Every experiment module uses these instead of reaching into another experiment, so the
//! experiments depend only on this module and [`protocol`](crate::protocol), never on each other
//! or on the [`grid`](crate::grid) that lists them.

use girl_gradient::Estimator;
use girl_mdp::Dataset;
use girl_solve::{FeatureSelection, Girl, Pgirl};
use serde::{Deserialize, Serialize};

use crate::{ExperimentError, Result};

/// Seed of one grid cell from the master seed and the cell's random factors (SplitMix64 mixing),
/// so that results never depend on scheduling.
pub fn cell_seed(master: u64, factors: &[u64]) -> u64 {
    let mut z = master;
    for &f in factors {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15).wrapping_add(f);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
    }
    z
}

/// The expert weights used for dimension `n`: (0.3, 0.7) in 2-D (docs/method.md §7.1), the Table 1
/// weights in 5-D (§7.3), uniform otherwise.
pub fn fixed_expert_weights(n: usize) -> Vec<f64> {
    match n {
        2 => vec![0.3, 0.7],
        5 => vec![0.0188, 0.2683, 0.0816, 0.5197, 0.1116],
        _ => vec![1.0 / n as f64; n],
    }
}

/// Draws expert weights uniformly on the simplex `Δ^{n−1}` (Dirichlet(1): normalized `−ln U`,
/// docs/method.md §7.2) from stream 0 of `seed`.
pub fn dirichlet_weights(seed: u64, n: usize) -> Vec<f64> {
    use rand::RngExt;
    let mut rng = girl_mdp::rng::stream(seed, 0);
    let e: Vec<f64> = (0..n).map(|_| -(1.0 - rng.random::<f64>()).ln()).collect();
    let s: f64 = e.iter().sum();
    e.iter().map(|v| v / s).collect()
}

/// Checks that an episode list is non-empty, increasing and at least `min`.
pub(crate) fn check_episodes(what: &str, episodes: &[usize], min: usize) -> Result<()> {
    if episodes.is_empty() || episodes[0] < min || episodes.windows(2).any(|w| w[1] <= w[0]) {
        return Err(ExperimentError::Config(format!(
            "{what}: episode counts must be increasing and at least {min}, got {episodes:?}"
        )));
    }
    Ok(())
}

/// An IRL algorithm of the experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Algorithm {
    /// PGIRL (docs/method.md §4) on the estimated Jacobian, with the data's feature pre-processing.
    Pgirl,
    /// GIRL's linear fast mode (§5): the simplex QP `min ‖Dω‖²` on the cached `D`.
    Girl,
    /// Paper-faithful GIRL (§5): Nelder–Mead re-estimating the gradient at every evaluation.
    GirlPaper,
}

impl Algorithm {
    /// Label for tables and legends.
    pub fn label(self) -> &'static str {
        match self {
            Algorithm::Pgirl => "PGIRL",
            Algorithm::Girl => "GIRL",
            Algorithm::GirlPaper => "GIRL (paper-faithful)",
        }
    }

    /// Name in CSV files (`pgirl`, `girl`, `girl-paper`).
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Pgirl => "pgirl",
            Algorithm::Girl => "girl",
            Algorithm::GirlPaper => "girl-paper",
        }
    }
}

/// Runs PGIRL or fast GIRL on `d`, with the data's feature pre-processing.
pub fn solve(
    algorithm: Algorithm,
    d: &faer::Mat<f64>,
    data: &Dataset,
) -> std::result::Result<Vec<f64>, String> {
    match algorithm {
        Algorithm::Pgirl => Pgirl::new()
            .solve_with_data(d, data)
            .map(|r| r.weights)
            .map_err(|e| e.to_string()),
        Algorithm::Girl => Girl::new()
            .solve_with_data(d, data)
            .map(|r| r.weights)
            .map_err(|e| e.to_string()),
        Algorithm::GirlPaper => Err("paper-faithful GIRL needs the policy".into()),
    }
}

/// [`solve`] with the data's feature selection computed beforehand (once per prefix, shared by
/// every estimator and algorithm): the same weights as `solve_with_data`.
pub fn solve_selected(
    algorithm: Algorithm,
    d: &faer::Mat<f64>,
    selection: &FeatureSelection,
    n_episodes: usize,
) -> std::result::Result<Vec<f64>, String> {
    match algorithm {
        Algorithm::Pgirl => Pgirl::new()
            .solve_with_selection(d, selection, Some(n_episodes))
            .map(|r| r.weights)
            .map_err(|e| e.to_string()),
        Algorithm::Girl => Girl::new()
            .solve_with_selection(d, selection)
            .map(|r| r.weights)
            .map_err(|e| e.to_string()),
        Algorithm::GirlPaper => Err("paper-faithful GIRL needs the policy".into()),
    }
}

/// Index into [`PALETTE`](crate::plot::PALETTE) of an estimator.
pub fn estimator_color(e: Estimator) -> usize {
    Estimator::ALL.iter().position(|&x| x == e).unwrap_or(5)
}

/// The letter of the panel for the `i`-th dimension (`a`, `b`, …).
pub fn panel_letter(i: usize) -> char {
    (b'a' + (i % 26) as u8) as char
}

/// `serde` for an [`Estimator`] as its short name (`r`, `rb`, `g`,
/// `gb`, `enac`).
pub mod estimator_name {
    use girl_gradient::Estimator;
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes the short name.
    pub fn serialize<S: Serializer>(e: &Estimator, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(e.short_name())
    }

    /// Parses a name.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Estimator, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// `serde` for a list of [`Estimator`]s as short names.
pub mod estimator_names {
    use girl_gradient::Estimator;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// Writes the short names.
    pub fn serialize<S: Serializer>(v: &[Estimator], s: S) -> Result<S::Ok, S::Error> {
        v.iter()
            .map(|e| e.short_name())
            .collect::<Vec<_>>()
            .serialize(s)
    }

    /// Parses the names.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Estimator>, D::Error> {
        let v = Vec::<String>::deserialize(d)?;
        v.iter()
            .map(|s| s.parse().map_err(serde::de::Error::custom))
            .collect()
    }
}
