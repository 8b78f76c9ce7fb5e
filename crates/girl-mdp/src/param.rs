//! The shared shapes for invalid scalar parameters, the discount factor and size limits.

use std::borrow::Cow;
use std::fmt;

/// A parameter outside its domain: the one shape every `girl-*` crate uses (name, value, reason).
///
/// `value` is the offending value as the caller wrote it (formatted with `Display`), or `None`
/// when the parameter is not a scalar (a matrix, a list) and the reason says what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid {name}{}: {reason}", value.as_ref().map(|v| format!(" = {v}")).unwrap_or_default())]
pub struct InvalidParameter {
    /// The parameter's name, e.g. `"gamma"` or `"ridge"`.
    pub name: Cow<'static, str>,
    /// The offending value, formatted.
    pub value: Option<String>,
    /// What the admissible domain is or what is wrong.
    pub reason: Cow<'static, str>,
}

impl InvalidParameter {
    /// A scalar parameter `name = value` outside its domain, described by `reason`.
    pub fn new(
        name: impl Into<Cow<'static, str>>,
        value: impl fmt::Display,
        reason: impl Into<Cow<'static, str>>,
    ) -> Self {
        Self {
            name: name.into(),
            value: Some(value.to_string()),
            reason: reason.into(),
        }
    }

    /// A non-scalar parameter `name` that is invalid; `reason` says why.
    pub fn without_value(
        name: impl Into<Cow<'static, str>>,
        reason: impl Into<Cow<'static, str>>,
    ) -> Self {
        Self {
            name: name.into(),
            value: None,
            reason: reason.into(),
        }
    }

    /// The same error under another parameter name (e.g. the command-line flag `--gamma` for a
    /// library's `gamma`).
    pub fn renamed(mut self, name: impl Into<Cow<'static, str>>) -> Self {
        self.name = name.into();
        self
    }
}

/// A discount factor `γ ∈ (0, 1]` (`docs/method.md` §1).
///
/// [`Discount::new`] is the only place in the workspace where the range is checked; every
/// function taking an `f64` discount validates it through here, so the error reads the same
/// everywhere. `γ = 1` (undiscounted) is valid for finite horizons only; infinite-horizon
/// quantities require [`Discount::below_one`].
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
pub struct Discount(f64);

impl Discount {
    /// `γ = 1`.
    pub const UNDISCOUNTED: Discount = Discount(1.0);

    /// Validates `0 < gamma ≤ 1` (NaN is rejected).
    pub fn new(gamma: f64) -> Result<Self, InvalidParameter> {
        if gamma > 0.0 && gamma <= 1.0 {
            Ok(Discount(gamma))
        } else {
            Err(InvalidParameter::new(
                "gamma",
                gamma,
                "the discount factor must lie in (0, 1]",
            ))
        }
    }

    /// `γ` as a number.
    #[inline]
    pub fn get(self) -> f64 {
        self.0
    }

    /// Whether `γ = 1`.
    #[inline]
    pub fn is_undiscounted(self) -> bool {
        self.0 == 1.0
    }

    /// Checks `γ < 1`, which infinite-horizon quantities (values, Q-functions, Riccati gains)
    /// need; `what` names the quantity in the error.
    pub fn below_one(self, what: &'static str) -> Result<Self, InvalidParameter> {
        if self.0 < 1.0 {
            Ok(self)
        } else {
            Err(InvalidParameter::new(
                "gamma",
                self.0,
                format!("{what} needs a discount factor below 1"),
            ))
        }
    }
}

impl TryFrom<f64> for Discount {
    type Error = InvalidParameter;
    fn try_from(gamma: f64) -> Result<Self, InvalidParameter> {
        Discount::new(gamma)
    }
}

impl From<Discount> for f64 {
    fn from(d: Discount) -> f64 {
        d.0
    }
}

impl fmt::Display for Discount {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(&self.0, f)
    }
}

/// The default for [`SizeLimit`]: 4 GiB, well below the memory of the machines the experiments
/// run on, and far above any dataset of the paper (the largest, 10⁴ LQR episodes of 50 steps
/// in 10 dimensions, is 120 MB).
pub const DEFAULT_MAX_BYTES: u64 = 4 << 30;

/// An upper bound on the memory one input or one generated dataset may claim, checked (with
/// overflow-checked arithmetic) before anything is allocated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SizeLimit {
    /// Bytes.
    pub max_bytes: u64,
}

impl Default for SizeLimit {
    fn default() -> Self {
        SizeLimit {
            max_bytes: DEFAULT_MAX_BYTES,
        }
    }
}

/// A requested size over a [`SizeLimit`] (or one whose byte count overflows `u64`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "{what} would need {} but the limit is {} (raise it with --max-memory)",
    bytes.map(format_bytes).unwrap_or_else(|| "more than 2^64 bytes".into()),
    format_bytes(*limit)
)]
pub struct TooLarge {
    /// What was being sized, e.g. `"a rollout of 10^12 episodes x 50 steps"`.
    pub what: String,
    /// The bytes it would need (`None`: the count overflows).
    pub bytes: Option<u64>,
    /// The limit in force.
    pub limit: u64,
}

/// `bytes` in the largest binary unit that keeps it ≥ 1, e.g. `1.5 GiB`.
pub fn format_bytes(bytes: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = bytes as f64;
    let mut unit = 0;
    while v >= 1024.0 && unit + 1 < UNITS.len() {
        v /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} B")
    } else {
        format!("{v:.1} {}", UNITS[unit])
    }
}

impl SizeLimit {
    /// A limit of `max_bytes`.
    pub fn new(max_bytes: u64) -> Self {
        SizeLimit { max_bytes }
    }

    /// Checks that `count` values of `elem_bytes` bytes each fit, where `count` is the product
    /// of `factors` (overflow-checked). Returns the byte count.
    pub fn check(
        &self,
        what: impl FnOnce() -> String,
        factors: &[usize],
        elem_bytes: usize,
    ) -> Result<u64, TooLarge> {
        let bytes = factors
            .iter()
            .try_fold(elem_bytes as u64, |acc, &f| acc.checked_mul(f as u64));
        match bytes {
            Some(b) if b <= self.max_bytes => Ok(b),
            _ => Err(TooLarge {
                what: what(),
                bytes,
                limit: self.max_bytes,
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn discount_accepts_exactly_the_half_open_interval() {
        for g in [1e-300, 0.5, 0.99, 1.0] {
            assert_eq!(Discount::new(g).unwrap().get(), g);
        }
        for g in [0.0, -0.0, -1.0, 1.0 + 1e-15, f64::NAN, f64::INFINITY] {
            let e = Discount::new(g).unwrap_err();
            assert_eq!(e.name, "gamma");
            assert!(e.to_string().contains("(0, 1]"), "{e}");
        }
        assert!(Discount::new(1.0).unwrap().below_one("LSPI").is_err());
        assert!(Discount::new(0.9).unwrap().below_one("LSPI").is_ok());
    }

    #[test]
    fn size_limit_checks_overflow_and_the_limit() {
        let lim = SizeLimit::new(1000);
        assert_eq!(lim.check(|| "x".into(), &[10, 12], 8), Ok(960));
        let e = lim.check(|| "x".into(), &[10, 13], 8).unwrap_err();
        assert_eq!(e.bytes, Some(1040));
        let e = lim.check(|| "x".into(), &[usize::MAX, 3], 8).unwrap_err();
        assert_eq!(e.bytes, None);
        assert!(e.to_string().contains("more than 2^64 bytes"), "{e}");
        assert_eq!(format_bytes(3 << 30), "3.0 GiB");
    }
}
