//! The Fourier grid: independent modes of a real field on an n x n periodic box,
//! packed in one vector, and radial binning.
//!
//! Storage follows the rfft half-plane (rows i = 0..n for q_y, columns j = 0..=n/2
//! for q_x). Of those, the independent modes are packed: first every complex mode
//! (each stands for q and -q), then the three self-conjugate real modes (the
//! Nyquist points (0, n/2), (n/2, 0), (n/2, n/2)). q = 0 is pinned and not stored.
//! The packed order is deterministic and the same for every field of a model.

use crate::scene::Bins;
use std::f64::consts::PI;

#[derive(Clone, Debug)]
pub struct ModeSet {
    pub n: usize,
    pub length: f64,
    pub area: f64,
    /// Modes `0..n_complex` are complex; `n_complex..len()` are real.
    pub n_complex: usize,
    /// Integer wave-vector indices (kx, ky) in -n/2..=n/2, q = 2 pi k / L.
    pub k: Vec<(i32, i32)>,
    pub qx: Vec<f64>,
    pub qy: Vec<f64>,
    pub q: Vec<f64>,
    /// Position (row, col) in the rfft half-plane layout.
    pub rfft_index: Vec<(usize, usize)>,
}

impl ModeSet {
    pub fn new(n: usize, length: f64) -> Self {
        assert!(n >= 4 && n.is_multiple_of(2));
        let h = n / 2;
        let mut complex = Vec::new();
        let mut real = Vec::new();
        for i in 0..n {
            for j in 0..=h {
                if i == 0 && j == 0 {
                    continue; // q = 0: pinned
                }
                let self_conj_col = j == 0 || j == h;
                if self_conj_col {
                    if i == 0 || i == h {
                        real.push((i, j));
                        continue;
                    }
                    if i > h {
                        continue; // conjugate of row n - i
                    }
                }
                complex.push((i, j));
            }
        }
        let n_complex = complex.len();
        let rfft_index: Vec<_> = complex.into_iter().chain(real).collect();
        let dq = 2.0 * PI / length;
        let k: Vec<(i32, i32)> = rfft_index
            .iter()
            .map(|&(i, j)| {
                let ky = if i > h { i as i32 - n as i32 } else { i as i32 };
                (j as i32, ky)
            })
            .collect();
        let qx: Vec<f64> = k.iter().map(|&(kx, _)| kx as f64 * dq).collect();
        let qy: Vec<f64> = k.iter().map(|&(_, ky)| ky as f64 * dq).collect();
        let q = qx.iter().zip(&qy).map(|(a, b)| a.hypot(*b)).collect();
        ModeSet {
            n,
            length,
            area: length * length,
            n_complex,
            k,
            qx,
            qy,
            q,
            rfft_index,
        }
    }

    pub fn len(&self) -> usize {
        self.k.len()
    }

    pub fn is_empty(&self) -> bool {
        self.k.is_empty()
    }

    pub fn is_real(&self, m: usize) -> bool {
        m >= self.n_complex
    }

    /// Number of full-plane wave vectors this packed mode stands for (2 or 1).
    pub fn multiplicity(&self, m: usize) -> u64 {
        if self.is_real(m) { 1 } else { 2 }
    }

    /// Squared integer index |k|^2, exact.
    pub fn k2(&self, m: usize) -> i64 {
        let (a, b) = self.k[m];
        (a as i64) * (a as i64) + (b as i64) * (b as i64)
    }

    /// Largest |q| on the grid (the corner).
    pub fn q_corner(&self) -> f64 {
        (self.n as f64 / 2.0) * 2.0 * PI / self.length * 2f64.sqrt()
    }
}

/// Radial bins over the packed modes.
#[derive(Clone, Debug)]
pub struct Binning {
    /// Bin of each packed mode.
    pub bin_of: Vec<u32>,
    /// Mean |q| of the member modes, weighted like the measurement (one per packed mode).
    pub q: Vec<f64>,
    /// Full-plane wave vectors per bin (q and -q both counted).
    pub modes: Vec<u64>,
    /// Packed modes per bin (the averaging weight).
    pub packed: Vec<u64>,
    /// Members of each bin, packed-mode indices.
    pub members: Vec<Vec<u32>>,
}

impl Binning {
    pub fn new(ms: &ModeSet, bins: Bins) -> Self {
        let n = ms.len();
        let raw: Vec<i64> = match bins {
            Bins::Distinct => (0..n).map(|m| ms.k2(m)).collect(),
            Bins::Shells(k) => {
                let width = ms.q_corner() / k as f64;
                (0..n)
                    .map(|m| (((ms.q[m] / width).ceil() as i64) - 1).clamp(0, k as i64 - 1))
                    .collect()
            }
        };
        let mut keys: Vec<i64> = raw.clone();
        keys.sort_unstable();
        keys.dedup();
        let bin_of: Vec<u32> = raw
            .iter()
            .map(|r| keys.binary_search(r).unwrap() as u32)
            .collect();
        let nb = keys.len();
        let mut members = vec![Vec::new(); nb];
        for (m, &b) in bin_of.iter().enumerate() {
            members[b as usize].push(m as u32);
        }
        let q = members
            .iter()
            .map(|mm| mm.iter().map(|&m| ms.q[m as usize]).sum::<f64>() / mm.len() as f64)
            .collect();
        let modes = members
            .iter()
            .map(|mm| mm.iter().map(|&m| ms.multiplicity(m as usize)).sum())
            .collect();
        let packed = members.iter().map(|mm| mm.len() as u64).collect();
        Binning {
            bin_of,
            q,
            modes,
            packed,
            members,
        }
    }

    pub fn len(&self) -> usize {
        self.q.len()
    }

    pub fn is_empty(&self) -> bool {
        self.q.is_empty()
    }

    /// Average of a per-mode quantity over each bin, with the measurement's weights.
    pub fn average(&self, f: impl Fn(usize) -> f64) -> Vec<f64> {
        self.members
            .iter()
            .map(|mm| mm.iter().map(|&m| f(m as usize)).sum::<f64>() / mm.len() as f64)
            .collect()
    }

    /// Per bin, its distinct |q| as (a member mode, that |q|'s share of the
    /// bin's packed modes): [`Binning::average`] of a quantity that depends on
    /// the mode through |q| only is sum share * f(mode), one call per |q|.
    pub fn q_shares(&self, ms: &ModeSet) -> Vec<Vec<(usize, f64)>> {
        self.members
            .iter()
            .map(|mm| {
                let mut by_k2: Vec<(i64, u32)> =
                    mm.iter().map(|&m| (ms.k2(m as usize), m)).collect();
                by_k2.sort_unstable();
                let mut out: Vec<(usize, f64)> = Vec::new();
                let mut last = None;
                for (k2, m) in by_k2 {
                    if last != Some(k2) {
                        out.push((m as usize, 0.0));
                        last = Some(k2);
                    }
                    out.last_mut().expect("pushed above").1 += 1.0 / mm.len() as f64;
                }
                out
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_modes() {
        for n in [4, 6, 8, 32] {
            let ms = ModeSet::new(n, 1.0);
            // n^2 real numbers minus the pinned q = 0: 2 per complex mode, 1 per real one.
            assert_eq!(2 * ms.n_complex + (ms.len() - ms.n_complex), n * n - 1);
            assert_eq!(ms.len() - ms.n_complex, 3);
            let b = Binning::new(&ms, Bins::Distinct);
            assert_eq!(b.modes.iter().sum::<u64>(), (n * n - 1) as u64);
            let s = Binning::new(&ms, Bins::Shells(5));
            assert_eq!(s.modes.iter().sum::<u64>(), (n * n - 1) as u64);
        }
    }

    #[test]
    fn distinct_bins_have_one_q() {
        let ms = ModeSet::new(8, 2.0);
        let b = Binning::new(&ms, Bins::Distinct);
        for mm in &b.members {
            let q0 = ms.q[mm[0] as usize];
            assert!(mm.iter().all(|&m| (ms.q[m as usize] - q0).abs() < 1e-12));
        }
        assert!((b.q[0] - 2.0 * PI / 2.0).abs() < 1e-12);
    }
}
