//! serde for the estimator name and [`GradientEstimate`] (the `serde` feature). Kept apart
//! from the estimators so that their code carries no serialization concerns.
//!
//! An [`Estimator`] is its short name (`"gb"`); it deserializes from any spelling
//! [`Estimator::from_str`](std::str::FromStr) accepts. A [`GradientEstimate`] is an object with
//! `jacobian` and `stderr` as lists of rows, `covariance` as a list of `d × d` matrices (or
//! `null`), `n_episodes`, `estimator` and `warnings`.

use girl_policy::serde_rows::{self, Rows};
use serde::ser::SerializeStruct;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::{Estimator, GradientEstimate};

impl Serialize for Estimator {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.short_name())
    }
}

impl<'de> Deserialize<'de> for Estimator {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

struct Covariances<'a>(&'a [faer::Mat<f64>]);

impl Serialize for Covariances<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        serde_rows::list::serialize(self.0, s)
    }
}

impl Serialize for GradientEstimate {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut st = s.serialize_struct("GradientEstimate", 6)?;
        st.serialize_field("jacobian", &Rows(&self.jacobian))?;
        st.serialize_field("stderr", &self.stderr.as_ref().map(Rows))?;
        st.serialize_field("covariance", &self.covariance.as_deref().map(Covariances))?;
        st.serialize_field("n_episodes", &self.n_episodes)?;
        st.serialize_field("estimator", &self.estimator)?;
        st.serialize_field("warnings", &self.warnings)?;
        st.end()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;

    #[test]
    fn estimator_is_its_short_name_and_an_estimate_is_rows() {
        for e in Estimator::ALL {
            let text = serde_json::to_string(&e).unwrap();
            assert_eq!(text, format!("\"{}\"", e.short_name()));
            assert_eq!(serde_json::from_str::<Estimator>(&text).unwrap(), e);
        }
        assert_eq!(
            serde_json::from_str::<Estimator>("\"gpomdp-baseline\"").unwrap(),
            Estimator::GpomdpBaseline
        );
        assert!(serde_json::from_str::<Estimator>("\"gpomdp2\"").is_err());
        let est = GradientEstimate {
            jacobian: Mat::from_fn(2, 1, |i, _| i as f64),
            stderr: None,
            covariance: Some(vec![Mat::from_fn(2, 2, |i, j| (i + j) as f64)]),
            n_episodes: 3,
            estimator: Estimator::Gpomdp,
            warnings: vec![],
        };
        assert_eq!(
            serde_json::to_string(&est).unwrap(),
            r#"{"jacobian":[[0.0],[1.0]],"stderr":null,"covariance":[[[0.0,1.0],[1.0,2.0]]],"n_episodes":3,"estimator":"g","warnings":[]}"#
        );
    }
}
