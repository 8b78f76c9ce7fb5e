//! The eNAC normal equations `(Σ_i ψ_i ψ_iᵀ) x = Σ_i ψ_i R_i`, solved through an SVD.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::svd::{self, ComputeSvdVectors};
use faer::{Col, Mat, Par};

use crate::{GradientError, Result};

/// Relative tolerance of the eNAC pseudo-inverse: after Jacobi equilibration
/// `M̃ = S M S` (`S = diag(M_jj^{-1/2})`, entries with `M_jj = 0` left unscaled), singular values
/// of `M̃` at or below `ENAC_RELATIVE_TOLERANCE · σ_max(M̃)` are treated as zero. Because
/// `M = ΨᵀΨ`, this is a relative tolerance of `10⁻⁶` on the singular values of the (equilibrated)
/// design matrix `Ψ`.
pub const ENAC_RELATIVE_TOLERANCE: f64 = 1e-12;

/// Reusable storage for the `(d+1) × (d+1)` solve: allocated when the dimension changes only.
pub(crate) struct EnacSolver {
    dim: usize,
    scaled: Mat<f64>,
    u: Mat<f64>,
    v: Mat<f64>,
    singular: Col<f64>,
    scale: Vec<f64>,
    /// The generalized inverse `G = S (S M S)⁺ S`, row-major `dim × dim`.
    pub(crate) ginv: Vec<f64>,
    mem: Option<MemBuffer>,
}

impl Default for EnacSolver {
    fn default() -> Self {
        Self {
            dim: 0,
            scaled: Mat::zeros(0, 0),
            u: Mat::zeros(0, 0),
            v: Mat::zeros(0, 0),
            singular: Col::zeros(0),
            scale: Vec::new(),
            ginv: Vec::new(),
            mem: None,
        }
    }
}

impl EnacSolver {
    fn ensure(&mut self, dim: usize) {
        if self.dim == dim && self.mem.is_some() {
            return;
        }
        self.dim = dim;
        self.scaled = Mat::zeros(dim, dim);
        self.u = Mat::zeros(dim, dim);
        self.v = Mat::zeros(dim, dim);
        self.singular = Col::zeros(dim);
        self.scale = vec![0.0; dim];
        self.ginv = vec![0.0; dim * dim];
        self.mem = Some(MemBuffer::new(svd::svd_scratch::<f64>(
            dim,
            dim,
            ComputeSvdVectors::Full,
            ComputeSvdVectors::Full,
            Par::Seq,
            Default::default(),
        )));
    }

    /// Computes `ginv` for the symmetric positive semi-definite `normal` (row-major
    /// `dim × dim`) and returns its numerical rank.
    pub(crate) fn factor(&mut self, normal: &[f64], dim: usize) -> Result<usize> {
        self.ensure(dim);
        for j in 0..dim {
            let m = normal[j * dim + j];
            self.scale[j] = if m > 0.0 { 1.0 / m.sqrt() } else { 1.0 };
        }
        for i in 0..dim {
            for j in 0..dim {
                self.scaled[(i, j)] = self.scale[i] * normal[i * dim + j] * self.scale[j];
            }
        }
        let mem = self.mem.as_mut().expect("allocated by ensure");
        svd::svd(
            self.scaled.as_ref(),
            self.singular.as_mut().as_diagonal_mut(),
            Some(self.u.as_mut()),
            Some(self.v.as_mut()),
            Par::Seq,
            MemStack::new(mem),
            Default::default(),
        )
        .map_err(|e| GradientError::LinearAlgebra(format!("eNAC normal equations: SVD {e:?}")))?;
        let largest = self.singular[0];
        let threshold = ENAC_RELATIVE_TOLERANCE * largest;
        let rank = (0..dim)
            .take_while(|&k| self.singular[k] > threshold)
            .count();
        for a in 0..dim {
            for b in 0..dim {
                let mut sum = 0.0;
                for k in 0..rank {
                    sum += self.v[(a, k)] * self.u[(b, k)] / self.singular[k];
                }
                self.ginv[a * dim + b] = self.scale[a] * sum * self.scale[b];
            }
        }
        Ok(rank)
    }
}
