//! serde for faer matrices as a list of rows, `[[m₀₀, m₀₁, …], [m₁₀, …], …]`: the layout of
//! every matrix in this workspace's JSON (`docs/formats.md`). Use it as
//! `#[serde(with = "girl_policy::serde_rows")]` on a `Mat<f64>` field, with
//! [`option`] on an `Option<Mat<f64>>` and [`list`] on a `Vec<Mat<f64>>`; [`Rows`] serializes
//! a borrowed matrix in hand-written impls. Deserializing checks that the rows are of equal
//! length (an empty list is a `0 × 0` matrix). Behind the `serde` feature.

use faer::Mat;
use serde::ser::SerializeSeq;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A borrowed matrix that serializes as its list of rows.
#[derive(Debug, Clone, Copy)]
pub struct Rows<'a>(pub &'a Mat<f64>);

struct Row<'a>(&'a Mat<f64>, usize);

impl Serialize for Row<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let m = self.0;
        let mut seq = s.serialize_seq(Some(m.ncols()))?;
        for j in 0..m.ncols() {
            seq.serialize_element(&m[(self.1, j)])?;
        }
        seq.end()
    }
}

impl Serialize for Rows<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.0.nrows()))?;
        for i in 0..self.0.nrows() {
            seq.serialize_element(&Row(self.0, i))?;
        }
        seq.end()
    }
}

fn from_rows<E: serde::de::Error>(rows: Vec<Vec<f64>>) -> Result<Mat<f64>, E> {
    let ncols = rows.first().map_or(0, Vec::len);
    if let Some(i) = rows.iter().position(|r| r.len() != ncols) {
        return Err(E::custom(format!(
            "matrix row {i} has {} entries, row 0 has {ncols}",
            rows[i].len()
        )));
    }
    Ok(Mat::from_fn(rows.len(), ncols, |i, j| rows[i][j]))
}

/// Serializes `m` as its list of rows.
pub fn serialize<S: Serializer>(m: &Mat<f64>, s: S) -> Result<S::Ok, S::Error> {
    Rows(m).serialize(s)
}

/// Reads a list of equal-length rows.
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Mat<f64>, D::Error> {
    from_rows(Vec::<Vec<f64>>::deserialize(d)?)
}

/// `Option<Mat<f64>>`: `null` or a list of rows.
pub mod option {
    use super::*;

    /// Serializes `None` as `null`, `Some(m)` as the rows of `m`.
    pub fn serialize<S: Serializer>(m: &Option<Mat<f64>>, s: S) -> Result<S::Ok, S::Error> {
        m.as_ref().map(Rows).serialize(s)
    }

    /// Reads `null` or a list of equal-length rows.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Mat<f64>>, D::Error> {
        Option::<Vec<Vec<f64>>>::deserialize(d)?
            .map(from_rows)
            .transpose()
    }
}

/// `Vec<Mat<f64>>`: a list of matrices, each a list of rows.
pub mod list {
    use super::*;

    /// Serializes each matrix as its rows.
    pub fn serialize<S: Serializer>(ms: &[Mat<f64>], s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(ms.len()))?;
        for m in ms {
            seq.serialize_element(&Rows(m))?;
        }
        seq.end()
    }

    /// Reads a list of matrices, each a list of equal-length rows.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Mat<f64>>, D::Error> {
        Vec::<Vec<Vec<f64>>>::deserialize(d)?
            .into_iter()
            .map(from_rows)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Serialize, Deserialize)]
    struct Holder {
        #[serde(with = "super")]
        m: Mat<f64>,
        #[serde(with = "option")]
        o: Option<Mat<f64>>,
        #[serde(with = "list")]
        l: Vec<Mat<f64>>,
    }

    #[test]
    fn matrices_are_lists_of_rows_and_round_trip() {
        let m = Mat::from_fn(2, 3, |i, j| (10 * i + j) as f64);
        let h = Holder {
            m: m.clone(),
            o: None,
            l: vec![m.clone(), Mat::zeros(1, 1)],
        };
        let text = serde_json::to_string(&h).unwrap();
        assert_eq!(
            text,
            r#"{"m":[[0.0,1.0,2.0],[10.0,11.0,12.0]],"o":null,"l":[[[0.0,1.0,2.0],[10.0,11.0,12.0]],[[0.0]]]}"#
        );
        let back: Holder = serde_json::from_str(&text).unwrap();
        assert_eq!(back.m, m);
        assert!(back.o.is_none());
        assert_eq!(back.l[0], m);
        let e = serde_json::from_str::<Holder>(r#"{"m":[[1,2],[3]],"o":null,"l":[]}"#);
        assert!(e.unwrap_err().to_string().contains("row 1 has 1 entries"));
    }
}
