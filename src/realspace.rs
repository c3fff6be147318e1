//! Packed Fourier modes -> real-space field on the n x n grid, through one
//! reusable complex FFT plan (along q_y, then along q_x two real rows per
//! transform). Only built when an observer needs real space.

use crate::grid::ModeSet;
use num_complex::Complex64;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// Plans shared by all replicas: one complex inverse transform of n, used along
/// q_y (columns) and, two real rows at a time, along q_x.
#[derive(Clone)]
pub struct Plans {
    n: usize,
    fft: Arc<dyn Fft<f64>>,
}

impl Plans {
    pub fn new(n: usize) -> Self {
        let fft = FftPlanner::new().plan_fft_inverse(n);
        Plans { n, fft }
    }
}

/// Per-replica buffers: no allocation per transform.
pub struct ToReal {
    plans: Plans,
    /// Column-major half plane: column j (q_x index) is `cols[j*s..j*s + n]`,
    /// s = `stride`.
    cols: Vec<Complex64>,
    /// n + 4: one cache line more than a column, so that the same row of
    /// consecutive columns does not fall in one L1 set (a stride of 4 KiB at
    /// n = 256 did, and the scatter and the gather missed L1 at every access).
    stride: usize,
    /// Rows i and i + 1 as one complex row z = a + i b.
    pair: Vec<Complex64>,
    scratch: Vec<Complex64>,
}

impl ToReal {
    pub fn new(plans: &Plans) -> Self {
        let n = plans.n;
        let h = n / 2;
        let stride = n + 4;
        ToReal {
            cols: vec![Complex64::new(0.0, 0.0); stride * (h + 1)],
            stride,
            pair: vec![Complex64::new(0.0, 0.0); n],
            scratch: vec![Complex64::new(0.0, 0.0); plans.fft.get_inplace_scratch_len()],
            plans: plans.clone(),
        }
    }

    /// h(x) = (1/A) sum_q h_q e^{i q.x} at the grid points, row-major `[y][x]` into `out`.
    ///
    /// The row passes take rows i and i + 1 together: with A, B their Hermitian
    /// half spectra, Z(k) = A(k) + i B(k) and Z(n - k) = conj A(k) + i conj B(k)
    /// transform to a + i b in one complex transform of n, which needs no
    /// twiddle pass (a real transform of n spends as long on its own as on its
    /// complex transform of n/2).
    pub fn transform(&mut self, ms: &ModeSet, packed: &[Complex64], out: &mut [f64]) {
        let (n, st) = (self.plans.n, self.stride);
        let h = n / 2;
        debug_assert_eq!(out.len(), n * n);
        // The mode set holds every q != 0 of the half plane, and the loop below
        // also writes the conjugate partners in columns 0 and n/2: every entry
        // but q = 0 is written, so only that one is cleared.
        debug_assert_eq!(ms.len() + 2 * (h - 1), n * (h + 1) - 1);
        self.cols[0] = Complex64::new(0.0, 0.0);
        for (&(i, j), &z) in ms.rfft_index.iter().zip(packed) {
            self.cols[j * st + i] = z;
            // Columns q_x = 0 and Nyquist hold q_y and -q_y: fill the conjugate partner.
            if (j == 0 || j == h) && i != 0 && i != h {
                self.cols[j * st + (n - i)] = z.conj();
            }
        }
        for j in 0..=h {
            self.plans
                .fft
                .process_with_scratch(&mut self.cols[j * st..j * st + n], &mut self.scratch);
        }
        let norm = 1.0 / ms.area;
        for (i, rows) in (0..n).step_by(2).zip(out.chunks_exact_mut(2 * n)) {
            let z = &mut self.pair[..];
            // Columns 0 and n/2 of a real row are real: their imaginary parts are
            // rounding residue, dropped as a real transform would.
            for k in [0, h] {
                let (a, b) = (self.cols[k * st + i], self.cols[k * st + i + 1]);
                z[k] = Complex64::new(a.re * norm, b.re * norm);
            }
            for k in 1..h {
                let (a, b) = (self.cols[k * st + i], self.cols[k * st + i + 1]);
                z[k] = Complex64::new(a.re - b.im, a.im + b.re) * norm;
                z[n - k] = Complex64::new(a.re + b.im, b.re - a.im) * norm;
            }
            self.plans.fft.process_with_scratch(z, &mut self.scratch);
            let (ra, rb) = rows.split_at_mut(n);
            for ((oa, ob), v) in ra.iter_mut().zip(rb.iter_mut()).zip(z.iter()) {
                *oa = v.re;
                *ob = v.im;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_mode_is_a_cosine() {
        let (n, l) = (8usize, 4.0);
        let ms = ModeSet::new(n, l);
        let mut packed = vec![Complex64::new(0.0, 0.0); ms.len()];
        // Mode k = (1, 2): h(x) = (2/A) Re(h_q e^{i q.x}) with both q and -q.
        let m = ms.k.iter().position(|&k| k == (1, 2)).unwrap();
        packed[m] = Complex64::new(3.0, 1.0);
        let mut t = ToReal::new(&Plans::new(n));
        let mut out = vec![0.0; n * n];
        t.transform(&ms, &packed, &mut out);
        let a = l / n as f64;
        for iy in 0..n {
            for ix in 0..n {
                let ph =
                    2.0 * std::f64::consts::PI / l * (1.0 * ix as f64 * a + 2.0 * iy as f64 * a);
                let want =
                    2.0 / (l * l) * (Complex64::new(3.0, 1.0) * Complex64::from_polar(1.0, ph)).re;
                assert!(
                    (out[iy * n + ix] - want).abs() < 1e-12,
                    "{} vs {want}",
                    out[iy * n + ix]
                );
            }
        }
    }

    /// Every mode at once, against the direct sum over q and -q: catches a
    /// wrong sign or a swapped row in the two-rows-per-transform separation,
    /// and the Nyquist rows and columns.
    #[test]
    fn random_field_is_the_direct_sum() {
        for (n, l) in [(8usize, 4.0), (6, 3.0), (4, 2.5)] {
            let ms = ModeSet::new(n, l);
            let packed: Vec<Complex64> = (0..ms.len())
                .map(|m| {
                    let (s, c) = (1.7 * m as f64 + 0.3).sin_cos();
                    Complex64::new(s, if ms.is_real(m) { 0.0 } else { c })
                })
                .collect();
            let mut t = ToReal::new(&Plans::new(n));
            let mut out = vec![0.0; n * n];
            t.transform(&ms, &packed, &mut out);
            let a = l / n as f64;
            let dq = 2.0 * std::f64::consts::PI / l;
            for iy in 0..n {
                for ix in 0..n {
                    let (x, y) = (ix as f64 * a, iy as f64 * a);
                    let want: f64 = (0..ms.len())
                        .map(|m| {
                            let (kx, ky) = ms.k[m];
                            let ph = dq * (kx as f64 * x + ky as f64 * y);
                            let e = (packed[m] * Complex64::from_polar(1.0, ph)).re;
                            // q and -q both, unless the mode is its own conjugate.
                            if ms.is_real(m) { e } else { 2.0 * e }
                        })
                        .sum::<f64>()
                        / ms.area;
                    let got = out[iy * n + ix];
                    assert!(
                        (got - want).abs() < 1e-12,
                        "n {n} ({ix}, {iy}): {got} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn parseval_for_a_random_field() {
        let (n, l) = (6usize, 3.0);
        let ms = ModeSet::new(n, l);
        let packed: Vec<Complex64> = (0..ms.len())
            .map(|m| {
                if ms.is_real(m) {
                    Complex64::new(0.3 * m as f64, 0.0)
                } else {
                    Complex64::new((m as f64).sin(), (m as f64).cos())
                }
            })
            .collect();
        let mut t = ToReal::new(&Plans::new(n));
        let mut out = vec![0.0; n * n];
        t.transform(&ms, &packed, &mut out);
        let mean_sq: f64 = out.iter().map(|v| v * v).sum::<f64>() / (n * n) as f64;
        let modes: f64 = (0..ms.len())
            .map(|m| ms.multiplicity(m) as f64 * packed[m].norm_sqr())
            .sum::<f64>()
            / (ms.area * ms.area);
        assert!((mean_sq - modes).abs() < 1e-12 * modes);
    }
}
