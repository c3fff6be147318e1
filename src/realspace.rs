//! Packed Fourier modes -> real-space field on the n x n grid, through reusable
//! FFT plans (rustfft along q_y, realfft's complex-to-real along q_x). Only built
//! when an observer or a force needs real space.

use crate::grid::ModeSet;
use num_complex::Complex64;
use realfft::{ComplexToReal, RealFftPlanner};
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// Plans shared by all replicas.
#[derive(Clone)]
pub struct Plans {
    n: usize,
    col: Arc<dyn Fft<f64>>,
    row: Arc<dyn ComplexToReal<f64>>,
}

impl Plans {
    pub fn new(n: usize) -> Self {
        let col = FftPlanner::new().plan_fft_inverse(n);
        let row = RealFftPlanner::<f64>::new().plan_fft_inverse(n);
        Plans { n, col, row }
    }
}

/// Per-replica buffers: no allocation per transform.
pub struct ToReal {
    plans: Plans,
    /// Column-major half plane: column j (q_x index) is `cols[j*n..(j+1)*n]`.
    cols: Vec<Complex64>,
    row_in: Vec<Complex64>,
    row_out: Vec<f64>,
    scratch_col: Vec<Complex64>,
    scratch_row: Vec<Complex64>,
}

impl ToReal {
    pub fn new(plans: &Plans) -> Self {
        let n = plans.n;
        let h = n / 2;
        ToReal {
            cols: vec![Complex64::new(0.0, 0.0); n * (h + 1)],
            row_in: vec![Complex64::new(0.0, 0.0); h + 1],
            row_out: vec![0.0; n],
            scratch_col: vec![Complex64::new(0.0, 0.0); plans.col.get_inplace_scratch_len()],
            scratch_row: vec![Complex64::new(0.0, 0.0); plans.row.get_scratch_len()],
            plans: plans.clone(),
        }
    }

    /// h(x) = (1/A) sum_q h_q e^{i q.x} at the grid points, row-major `[y][x]` into `out`.
    pub fn transform(&mut self, ms: &ModeSet, packed: &[Complex64], out: &mut [f64]) {
        let n = self.plans.n;
        let h = n / 2;
        debug_assert_eq!(out.len(), n * n);
        self.cols
            .iter_mut()
            .for_each(|c| *c = Complex64::new(0.0, 0.0));
        for (&(i, j), &z) in ms.rfft_index.iter().zip(packed) {
            self.cols[j * n + i] = z;
            // Columns q_x = 0 and Nyquist hold q_y and -q_y: fill the conjugate partner.
            if (j == 0 || j == h) && i != 0 && i != h {
                self.cols[j * n + (n - i)] = z.conj();
            }
        }
        for j in 0..=h {
            self.plans
                .col
                .process_with_scratch(&mut self.cols[j * n..(j + 1) * n], &mut self.scratch_col);
        }
        let norm = 1.0 / ms.area;
        for i in 0..n {
            for j in 0..=h {
                self.row_in[j] = self.cols[j * n + i];
            }
            // Hermitian columns transform to real values; remove the rounding residue
            // that realfft's inverse would reject.
            self.row_in[0].im = 0.0;
            self.row_in[h].im = 0.0;
            self.plans
                .row
                .process_with_scratch(&mut self.row_in, &mut self.row_out, &mut self.scratch_row)
                .expect("buffer lengths fixed at construction");
            for (o, v) in out[i * n..(i + 1) * n].iter_mut().zip(&self.row_out) {
                *o = v * norm;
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
