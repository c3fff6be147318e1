//! Small dense matrices for the per-mode blocks of the linear operator.
//!
//! Blocks are tiny (1x1 for a single height field, 2x2 for (h, o_L), 2x2 for two
//! sheets), so a fixed-capacity array with a runtime dimension is enough; no BLAS.

/// Largest block dimension any model uses.
pub const MAX_DIM: usize = 4;

/// A real `dim x dim` matrix stored in a fixed-size array.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mat {
    pub dim: usize,
    pub a: [[f64; MAX_DIM]; MAX_DIM],
}

impl Mat {
    pub fn zeros(dim: usize) -> Self {
        assert!(
            dim >= 1 && dim <= MAX_DIM,
            "block dimension {dim} out of range"
        );
        Mat {
            dim,
            a: [[0.0; MAX_DIM]; MAX_DIM],
        }
    }

    pub fn identity(dim: usize) -> Self {
        let mut m = Self::zeros(dim);
        for i in 0..dim {
            m.a[i][i] = 1.0;
        }
        m
    }

    /// A 1x1 matrix.
    pub fn scalar(x: f64) -> Self {
        let mut m = Self::zeros(1);
        m.a[0][0] = x;
        m
    }

    pub fn from_rows(rows: &[&[f64]]) -> Self {
        let mut m = Self::zeros(rows.len());
        for (i, r) in rows.iter().enumerate() {
            assert_eq!(r.len(), rows.len());
            m.a[i][..r.len()].copy_from_slice(r);
        }
        m
    }

    pub fn diag(d: &[f64]) -> Self {
        let mut m = Self::zeros(d.len());
        for (i, &x) in d.iter().enumerate() {
            m.a[i][i] = x;
        }
        m
    }

    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.a[i][j]
    }

    pub fn mul(&self, o: &Mat) -> Mat {
        assert_eq!(self.dim, o.dim);
        let mut r = Mat::zeros(self.dim);
        for i in 0..self.dim {
            for j in 0..self.dim {
                let mut s = 0.0;
                for k in 0..self.dim {
                    s += self.a[i][k] * o.a[k][j];
                }
                r.a[i][j] = s;
            }
        }
        r
    }

    pub fn transpose(&self) -> Mat {
        let mut r = Mat::zeros(self.dim);
        for i in 0..self.dim {
            for j in 0..self.dim {
                r.a[i][j] = self.a[j][i];
            }
        }
        r
    }

    pub fn scale(&self, s: f64) -> Mat {
        let mut r = *self;
        for i in 0..self.dim {
            for j in 0..self.dim {
                r.a[i][j] *= s;
            }
        }
        r
    }

    pub fn add(&self, o: &Mat) -> Mat {
        let mut r = *self;
        for i in 0..self.dim {
            for j in 0..self.dim {
                r.a[i][j] += o.a[i][j];
            }
        }
        r
    }

    pub fn is_finite(&self) -> bool {
        (0..self.dim).all(|i| (0..self.dim).all(|j| self.a[i][j].is_finite()))
    }

    /// Lower Cholesky factor of a symmetric positive-definite matrix.
    pub fn cholesky(&self) -> Option<Mat> {
        let n = self.dim;
        let mut l = Mat::zeros(n);
        for j in 0..n {
            let mut d = self.a[j][j];
            for k in 0..j {
                d -= l.a[j][k] * l.a[j][k];
            }
            if !(d > 0.0) {
                return None;
            }
            let d = d.sqrt();
            l.a[j][j] = d;
            for i in j + 1..n {
                let mut s = self.a[i][j];
                for k in 0..j {
                    s -= l.a[i][k] * l.a[j][k];
                }
                l.a[i][j] = s / d;
            }
        }
        Some(l)
    }

    /// Inverse of a lower-triangular matrix (forward substitution).
    pub fn lower_inverse(&self) -> Mat {
        let n = self.dim;
        let mut inv = Mat::zeros(n);
        for c in 0..n {
            for i in 0..n {
                let mut s = if i == c { 1.0 } else { 0.0 };
                for k in 0..i {
                    s -= self.a[i][k] * inv.a[k][c];
                }
                inv.a[i][c] = s / self.a[i][i];
            }
        }
        inv
    }

    /// Eigenvalues (ascending) and orthonormal eigenvectors (columns) of a symmetric
    /// matrix, by cyclic Jacobi rotations: exact to rounding for these sizes.
    pub fn sym_eigen(&self) -> ([f64; MAX_DIM], Mat) {
        let n = self.dim;
        let mut a = *self;
        let mut v = Mat::identity(n);
        for _sweep in 0..64 {
            let mut off = 0.0;
            let mut diag = 0.0;
            for i in 0..n {
                diag += a.a[i][i] * a.a[i][i];
                for j in i + 1..n {
                    off += a.a[i][j] * a.a[i][j];
                }
            }
            if off <= 1e-32 * diag || off == 0.0 {
                break;
            }
            for p in 0..n {
                for q in p + 1..n {
                    let apq = a.a[p][q];
                    if apq == 0.0 {
                        continue;
                    }
                    let theta = (a.a[q][q] - a.a[p][p]) / (2.0 * apq);
                    let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                    let t = if theta == 0.0 { 1.0 } else { t };
                    let c = 1.0 / (t * t + 1.0).sqrt();
                    let s = t * c;
                    for k in 0..n {
                        let akp = a.a[k][p];
                        let akq = a.a[k][q];
                        a.a[k][p] = c * akp - s * akq;
                        a.a[k][q] = s * akp + c * akq;
                    }
                    for k in 0..n {
                        let apk = a.a[p][k];
                        let aqk = a.a[q][k];
                        a.a[p][k] = c * apk - s * aqk;
                        a.a[q][k] = s * apk + c * aqk;
                    }
                    for k in 0..n {
                        let vkp = v.a[k][p];
                        let vkq = v.a[k][q];
                        v.a[k][p] = c * vkp - s * vkq;
                        v.a[k][q] = s * vkp + c * vkq;
                    }
                }
            }
        }
        // Sort ascending.
        let mut idx: Vec<usize> = (0..n).collect();
        idx.sort_by(|&i, &j| a.a[i][i].total_cmp(&a.a[j][j]));
        let mut w = [0.0; MAX_DIM];
        let mut vs = Mat::zeros(n);
        for (new, &old) in idx.iter().enumerate() {
            w[new] = a.a[old][old];
            for k in 0..n {
                vs.a[k][new] = v.a[k][old];
            }
        }
        (w, vs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigen_reconstructs_matrix() {
        let m = Mat::from_rows(&[&[4.0, 1.0, 0.5], &[1.0, 3.0, 0.2], &[0.5, 0.2, 1.0]]);
        let (w, v) = m.sym_eigen();
        let r = v.mul(&Mat::diag(&w[..3])).mul(&v.transpose());
        for i in 0..3 {
            for j in 0..3 {
                assert!((r.a[i][j] - m.a[i][j]).abs() < 1e-12);
            }
        }
        assert!(w[0] <= w[1] && w[1] <= w[2]);
    }

    #[test]
    fn cholesky_and_inverse() {
        let m = Mat::from_rows(&[&[4.0, 2.0], &[2.0, 3.0]]);
        let l = m.cholesky().unwrap();
        let r = l.mul(&l.transpose());
        assert!((r.a[1][1] - 3.0).abs() < 1e-14);
        let li = l.lower_inverse();
        let id = l.mul(&li);
        assert!((id.a[0][0] - 1.0).abs() < 1e-14 && id.a[1][0].abs() < 1e-14);
    }
}
