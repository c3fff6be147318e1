//! Block averages: the one way observers turn a correlated time series into a
//! mean with an honest error bar, mergeable across replicas.
//!
//! Each replica groups consecutive samples into blocks of `block_len` samples
//! (chosen by the plan so that a block spans many correlation times), and keeps
//! each block's sum and count. Blocks of different replicas are independent.
//! Errors come from the delete-one-block jackknife, which for a plain mean equals
//! the standard error of the block means, and also serves derived quantities such
//! as fitted rates. Merging appends blocks in replica order, so the result does
//! not depend on threads.

/// Most blocks kept after merging by default; beyond this, neighbouring blocks are combined.
pub const MAX_BLOCKS: usize = 2048;

#[derive(Clone, Debug, PartialEq)]
pub struct BlockedSeries {
    pub dim: usize,
    pub block_len: u64,
    /// Blocks kept at most after merging.
    pub max_blocks: usize,
    cur: Vec<f64>,
    cur_n: u64,
    /// Completed blocks: `dim` sums each.
    sums: Vec<f64>,
    counts: Vec<u64>,
}

impl BlockedSeries {
    pub fn new(dim: usize, block_len: u64) -> Self {
        BlockedSeries {
            dim,
            block_len: block_len.max(1),
            max_blocks: MAX_BLOCKS,
            cur: vec![0.0; dim],
            cur_n: 0,
            sums: Vec::new(),
            counts: Vec::new(),
        }
    }

    /// Add one sample (a vector of `dim` numbers).
    pub fn push(&mut self, x: &[f64]) {
        debug_assert_eq!(x.len(), self.dim);
        for (c, v) in self.cur.iter_mut().zip(x) {
            *c += v;
        }
        self.cur_n += 1;
        if self.cur_n == self.block_len {
            self.close_block();
        }
    }

    fn close_block(&mut self) {
        self.sums.extend_from_slice(&self.cur);
        self.counts.push(self.cur_n);
        self.cur.iter_mut().for_each(|c| *c = 0.0);
        self.cur_n = 0;
    }

    /// End of a replica: a partial block of at least half the length stands on its
    /// own, a shorter one joins the previous block (or stands alone if it is the only one).
    pub fn finish(&mut self) {
        if self.cur_n == 0 {
            return;
        }
        if 2 * self.cur_n >= self.block_len || self.counts.is_empty() {
            self.close_block();
        } else {
            let k = self.counts.len() - 1;
            for (s, c) in self.sums[k * self.dim..].iter_mut().zip(&self.cur) {
                *s += c;
            }
            self.counts[k] += self.cur_n;
            self.cur.iter_mut().for_each(|c| *c = 0.0);
            self.cur_n = 0;
        }
    }

    /// Append another (finished) series' blocks after this one's.
    pub fn merge(&mut self, other: &BlockedSeries) {
        assert_eq!(self.dim, other.dim);
        assert!(
            self.cur_n == 0 && other.cur_n == 0,
            "merge finished series only"
        );
        self.sums.extend_from_slice(&other.sums);
        self.counts.extend_from_slice(&other.counts);
        while self.counts.len() > self.max_blocks.max(2) {
            self.halve();
        }
    }

    /// Combine blocks pairwise (0+1, 2+3, ...).
    fn halve(&mut self) {
        let d = self.dim;
        let nb = self.counts.len();
        let mut sums = Vec::with_capacity(nb / 2 * d + d);
        let mut counts = Vec::with_capacity(nb / 2 + 1);
        for k in (0..nb).step_by(2) {
            let mut s = self.sums[k * d..(k + 1) * d].to_vec();
            let mut c = self.counts[k];
            if k + 1 < nb {
                for (a, b) in s.iter_mut().zip(&self.sums[(k + 1) * d..(k + 2) * d]) {
                    *a += b;
                }
                c += self.counts[k + 1];
            }
            sums.extend_from_slice(&s);
            counts.push(c);
        }
        self.sums = sums;
        self.counts = counts;
    }

    pub fn n_blocks(&self) -> usize {
        self.counts.len()
    }

    pub fn n_samples(&self) -> u64 {
        self.counts.iter().sum()
    }

    fn totals(&self) -> (Vec<f64>, u64) {
        let mut t = vec![0.0; self.dim];
        for k in 0..self.counts.len() {
            for (a, b) in t
                .iter_mut()
                .zip(&self.sums[k * self.dim..(k + 1) * self.dim])
            {
                *a += b;
            }
        }
        (t, self.n_samples())
    }

    pub fn mean(&self) -> Vec<f64> {
        let (t, n) = self.totals();
        t.iter().map(|x| x / n as f64).collect()
    }

    /// Jackknife estimate and error of a function of the mean vector.
    /// The estimate is `f(mean)`; the error is NaN with fewer than two blocks.
    pub fn jackknife(&self, f: impl Fn(&[f64]) -> Vec<f64>) -> (Vec<f64>, Vec<f64>) {
        let (t, n) = self.totals();
        let mean: Vec<f64> = t.iter().map(|x| x / n as f64).collect();
        let est = f(&mean);
        let nb = self.counts.len();
        if nb < 2 {
            return (est.clone(), vec![f64::NAN; est.len()]);
        }
        let mut thetas = Vec::with_capacity(nb);
        let mut loo = vec![0.0; self.dim];
        for k in 0..nb {
            let nk = (n - self.counts[k]) as f64;
            for ((l, a), b) in loo
                .iter_mut()
                .zip(&t)
                .zip(&self.sums[k * self.dim..(k + 1) * self.dim])
            {
                *l = (a - b) / nk;
            }
            thetas.push(f(&loo));
        }
        let m = est.len();
        let mut err = vec![0.0; m];
        for i in 0..m {
            let avg = thetas.iter().map(|th| th[i]).sum::<f64>() / nb as f64;
            let ss = thetas.iter().map(|th| (th[i] - avg).powi(2)).sum::<f64>();
            err[i] = (ss * (nb as f64 - 1.0) / nb as f64).sqrt();
        }
        (est, err)
    }

    /// Mean and its standard error.
    pub fn mean_err(&self) -> (Vec<f64>, Vec<f64>) {
        self.jackknife(|m| m.to_vec())
    }
}

/// One [`BlockedSeries`] per bin, each with the block length its own correlation
/// time needs: fast bins get many short blocks, slow bins fewer long ones.
#[derive(Clone, Debug, PartialEq)]
pub struct SeriesSet {
    pub parts: Vec<BlockedSeries>,
}

impl SeriesSet {
    /// `dim` numbers per sample in every part; `lens[i]` is part i's block length;
    /// `budget` bounds the numbers kept in all parts' blocks together.
    pub fn new(dim: usize, lens: &[u64], budget: usize) -> Self {
        let per_part = budget / (dim * lens.len()).max(1);
        let max_blocks = per_part.clamp(64, MAX_BLOCKS);
        let parts = lens
            .iter()
            .map(|&l| {
                let mut s = BlockedSeries::new(dim, l);
                s.max_blocks = max_blocks;
                s
            })
            .collect();
        SeriesSet { parts }
    }
    pub fn finish(&mut self) {
        self.parts.iter_mut().for_each(|p| p.finish());
    }
    pub fn merge(&mut self, other: &SeriesSet) {
        for (a, b) in self.parts.iter_mut().zip(&other.parts) {
            a.merge(b);
        }
    }
    /// Fewest and most blocks over the parts.
    pub fn block_range(&self) -> (usize, usize) {
        let it = self.parts.iter().map(|p| p.n_blocks());
        (it.clone().min().unwrap_or(0), it.max().unwrap_or(0))
    }
    pub fn n_samples(&self) -> u64 {
        self.parts.first().map(|p| p.n_samples()).unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jackknife_of_mean_is_standard_error() {
        let mut s = BlockedSeries::new(1, 2);
        for x in [1.0, 3.0, 2.0, 2.0, 5.0, 7.0] {
            s.push(&[x]);
        }
        s.finish();
        // Block means 2, 2, 6: mean 10/3, sd of means sqrt(16/3 / 2)... stderr = sd/sqrt(3).
        let (m, e) = s.mean_err();
        assert!((m[0] - 10.0 / 3.0).abs() < 1e-12);
        let bm = [2.0f64, 2.0, 6.0];
        let var = bm.iter().map(|b| (b - 10.0 / 3.0).powi(2)).sum::<f64>() / 2.0;
        assert!((e[0] - (var / 3.0).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn merge_is_order_deterministic_and_capped() {
        let mut a = BlockedSeries::new(2, 1);
        for i in 0..(3 * MAX_BLOCKS) {
            a.push(&[i as f64, 1.0]);
        }
        a.finish();
        let mut total = BlockedSeries::new(2, 1);
        total.merge(&a);
        assert!(total.n_blocks() <= MAX_BLOCKS);
        assert_eq!(total.n_samples(), 3 * MAX_BLOCKS as u64);
        assert_eq!(total.mean()[1], 1.0);
    }
}
