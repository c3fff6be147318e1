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
            (1..=MAX_DIM).contains(&dim),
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
    /// Whether the matrix equals its transpose to relative rounding.
    pub fn is_symmetric(&self) -> bool {
        let n = self.dim;
        let scale = (0..n)
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .map(|(i, j)| self.a[i][j].abs())
            .fold(0.0, f64::max);
        (0..n).all(|i| (0..i).all(|j| (self.a[i][j] - self.a[j][i]).abs() <= 1e-14 * scale))
    }

    /// Inverse of a symmetric positive definite matrix (None if it is not).
    pub fn spd_inverse(&self) -> Option<Mat> {
        let li = self.cholesky()?.lower_inverse();
        Some(li.transpose().mul(&li))
    }

    /// B with B B^T = self for a symmetric positive semidefinite matrix (negative
    /// rounding-level eigenvalues clipped to zero).
    pub fn psd_sqrt(&self) -> Mat {
        let n = self.dim;
        let (w, v) = self.sym_eigen();
        let d: Vec<f64> = w[..n].iter().map(|&x| x.max(0.0).sqrt()).collect();
        v.mul(&Mat::diag(&d))
    }

    pub fn norm_inf(&self) -> f64 {
        (0..self.dim)
            .map(|i| self.a[i][..self.dim].iter().map(|x| x.abs()).sum::<f64>())
            .fold(0.0, f64::max)
    }

    /// Complex eigenvalues of a general matrix, ordered by ascending real part:
    /// roots of the characteristic polynomial (Faddeev–LeVerrier coefficients)
    /// by simultaneous Weierstrass (Durand–Kerner) iteration. For the small,
    /// non-symmetric blocks of underdamped fields.
    pub fn eigenvalues(&self) -> Vec<num_complex::Complex64> {
        use num_complex::Complex64 as C;
        let n = self.dim;
        // Scale to unit norm so the coefficients stay in range.
        let s = self.norm_inf().max(f64::MIN_POSITIVE);
        let a = self.scale(1.0 / s);
        // Faddeev–LeVerrier: p(x) = x^n + c[1] x^{n-1} + ... + c[n].
        let mut c = vec![0.0; n + 1];
        c[0] = 1.0;
        let mut m = Mat::zeros(n);
        for k in 1..=n {
            // M_k = A M_{k-1} + c_{k-1} I, c_k = -tr(A M_k)/k.
            let mut mk = a.mul(&m);
            for i in 0..n {
                mk.a[i][i] += c[k - 1];
            }
            let am = a.mul(&mk);
            c[k] = -(0..n).map(|i| am.a[i][i]).sum::<f64>() / k as f64;
            m = mk;
        }
        let p = |x: C| c.iter().fold(C::new(0.0, 0.0), |acc, &ck| acc * x + ck);
        let mut z: Vec<C> = (0..n)
            .map(|k| {
                C::from_polar(1.0, 0.4 + 2.0 * std::f64::consts::PI * k as f64 / n as f64) * 0.9
            })
            .collect();
        for _ in 0..500 {
            let mut change = 0.0f64;
            for i in 0..n {
                let mut den = C::new(1.0, 0.0);
                for j in 0..n {
                    if j != i {
                        den *= z[i] - z[j];
                    }
                }
                let step = p(z[i]) / den;
                z[i] -= step;
                change = change.max(step.norm());
            }
            if change < 1e-15 {
                break;
            }
        }
        let mut out: Vec<C> = z.into_iter().map(|x| x * s).collect();
        out.sort_by(|x, y| x.re.total_cmp(&y.re));
        out
    }
}

/// Exact Ornstein–Uhlenbeck propagators of dx = -M x dt + G dW, G G^T = Q, over
/// time t: D = e^{-M t} and the covariance Sigma(t) = int_0^t e^{-M s} Q e^{-M^T s} ds.
/// Taylor series on t / 2^k (with ||M|| t / 2^k < 2^-8) and k doublings,
/// Sigma(2 tau) = Sigma(tau) + D(tau) Sigma(tau) D(tau)^T: no cancellation at small
/// t, and valid for non-normal M (underdamped fields).
pub fn ou_propagators(m: &Mat, q: &Mat, t: f64) -> (Mat, Mat) {
    let n = m.dim;
    let norm = m.norm_inf() * t;
    let k = if norm > 0.0 {
        (norm.log2().ceil() + 8.0).max(0.0) as i32
    } else {
        0
    };
    let tau = t / 2f64.powi(k);
    let mt = m.scale(-tau);
    // D(tau) = sum (-M tau)^j / j!, Sigma(tau) = sum_j tau^{j+1}/(j+1)! * S_j with
    // S_0 = Q, S_j = -(M S_{j-1} + S_{j-1} M^T) (the derivatives of Sigma at 0).
    let mut d = Mat::identity(n);
    let mut term = Mat::identity(n);
    for j in 1..=12 {
        term = term.mul(&mt).scale(1.0 / j as f64);
        d = d.add(&term);
    }
    let mut sigma = q.scale(tau);
    let mut sj = *q;
    let mut coef = tau;
    for j in 1..=8 {
        sj = m.mul(&sj).add(&sj.mul(&m.transpose())).scale(-1.0);
        coef *= tau / (j + 1) as f64;
        sigma = sigma.add(&sj.scale(coef));
    }
    for _ in 0..k {
        sigma = sigma.add(&d.mul(&sigma).mul(&d.transpose()));
        d = d.mul(&d);
    }
    let sigma = sigma.add(&sigma.transpose()).scale(0.5);
    (d, sigma)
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

    #[test]
    fn ou_propagators_match_scalar_closed_form_at_any_t() {
        for &(m, t) in &[(2.0, 1e-12), (2.0, 1e-3), (2.0, 0.7), (2.0, 40.0)] {
            let (d, s) = ou_propagators(&Mat::scalar(m), &Mat::scalar(3.0), t);
            let want_s = -3.0 * (-2.0 * m * t).exp_m1() / (2.0 * m);
            // Squarings amplify relative rounding as 2^k: about 1e-11 at e^-80.
            assert!((d.a[0][0] / (-m * t).exp() - 1.0).abs() < 1e-10, "t = {t}");
            assert!(
                (s.a[0][0] / want_s - 1.0).abs() < 1e-12,
                "t = {t}: {} vs {want_s}",
                s.a[0][0]
            );
        }
    }

    #[test]
    fn eigenvalues_of_a_damped_oscillator() {
        // x'' + g x' + w0^2 x: companion matrix [[0, -1], [w0^2, g]] has -g/2 +- i w.
        let (g, w0sq) = (0.5, 4.0);
        let ev = Mat::from_rows(&[&[0.0, -1.0], &[w0sq, g]]).eigenvalues();
        let w = (w0sq - g * g / 4.0f64).sqrt();
        for z in &ev {
            assert!(
                (z.re - g / 2.0).abs() < 1e-12 && (z.im.abs() - w).abs() < 1e-12,
                "{z}"
            );
        }
        // A symmetric matrix: the same as the Jacobi eigenvalues.
        let m = Mat::from_rows(&[&[4.0, 1.0, 0.5], &[1.0, 3.0, 0.2], &[0.5, 0.2, 1.0]]);
        let (w, _) = m.sym_eigen();
        for (z, x) in m.eigenvalues().iter().zip(&w[..3]) {
            assert!((z.re - x).abs() < 1e-10 && z.im.abs() < 1e-10);
        }
    }
}
