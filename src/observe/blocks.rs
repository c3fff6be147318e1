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

use crate::checkpoint::codec::{Dec, Enc};
use crate::error::{Error, Result};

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

/// What a [`SeriesSet`] will hold, without its buffers: `dim` numbers per
/// sample in each of `lens.len()` parts, part i in blocks of `lens[i]` samples,
/// the blocks kept by all parts together bounded by about `budget` numbers, one
/// sample per `observations` observations (1, or a window's or segment's
/// length). The memory estimate of a plan counts from it without allocating
/// anything.
#[derive(Clone, Debug, PartialEq)]
pub struct SeriesShape {
    pub dim: usize,
    pub lens: Vec<u64>,
    pub budget: usize,
    pub observations: u64,
}

impl SeriesShape {
    pub fn new(dim: usize, lens: &[u64], budget: usize) -> Self {
        SeriesShape {
            dim,
            lens: lens.to_vec(),
            budget,
            observations: 1,
        }
    }
    /// The same shape with one sample per `observations` observations.
    pub fn one_per(self, observations: u64) -> Self {
        SeriesShape {
            observations: observations.max(1),
            ..self
        }
    }
    /// Blocks each part keeps at most after merging.
    fn max_blocks(&self) -> usize {
        (self.budget / (self.dim * self.lens.len()).max(1)).clamp(64, MAX_BLOCKS)
    }
    /// The empty series set of this shape.
    pub fn build(&self) -> SeriesSet {
        let max_blocks = self.max_blocks();
        let parts = self
            .lens
            .iter()
            .map(|&l| {
                let mut s = BlockedSeries::new(self.dim, l);
                s.max_blocks = max_blocks;
                s
            })
            .collect();
        SeriesSet { parts }
    }
    /// Bytes the blocks of an ensemble of `replicas` replicas of `observations`
    /// observations each can hold at once: `in_flight` replicas accumulating
    /// (their completed blocks and current block) and the pool of finished ones
    /// (replicas are kept apart until a group fills a part's `max_blocks`, so
    /// at most about twice that per part).
    pub fn bytes_bound(&self, observations: u64, replicas: u64, in_flight: u64) -> u64 {
        let (dim, max_blocks) = (self.dim as u64, self.max_blocks() as u64);
        let samples = observations / self.observations;
        self.lens
            .iter()
            .map(|&l| {
                let per_block = dim + 1;
                let blocks = samples / l.max(1) + 1;
                let pooled = (replicas * blocks).min(2 * max_blocks.max(blocks));
                8 * (in_flight * (blocks * per_block + dim) + pooled * per_block)
            })
            .sum()
    }
}

/// One [`BlockedSeries`] per bin, each with the block length its own correlation
/// time needs: fast bins get many short blocks, slow bins fewer long ones.
#[derive(Clone, Debug, PartialEq)]
pub struct SeriesSet {
    pub parts: Vec<BlockedSeries>,
}

impl SeriesSet {
    /// The parts of several shapes, in order.
    pub fn from_shapes(shapes: &[SeriesShape]) -> Self {
        SeriesSet {
            parts: shapes.iter().flat_map(|s| s.build().parts).collect(),
        }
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

/// The ensemble's canonical merge, the same whether the replicas ran in one
/// process or in slices merged later (`flicker merge`). In each part (bin), replica
/// r belongs to group r >> level, the level being the smallest with
/// ceil(N / 2^level) x (blocks per replica) <= the part's block cap, N the whole
/// ensemble's size. A group's series is the elementwise sum of its replicas'
/// blocks in replica order (the k-th block of each: still independent blocks), and
/// the final series concatenates the groups in order. Every floating-point sum is
/// thus fixed by (N, r) alone: any split of the replicas gives the same bits.
#[derive(Clone, Debug, PartialEq)]
pub struct Pool {
    pub n_total: u64,
    /// Per part: items in replica order.
    pub parts: Vec<Vec<PoolItem>>,
    template: SeriesSet,
}

/// The summed blocks of replicas `start..end`: one replica, or a complete group.
#[derive(Clone, Debug, PartialEq)]
pub struct PoolItem {
    pub start: u64,
    pub end: u64,
    pub series: BlockedSeries,
}

impl BlockedSeries {
    /// Add another series' blocks to this one's, block by block (same block structure).
    fn add_blocks(&mut self, other: &BlockedSeries) {
        assert_eq!(
            self.counts.len(),
            other.counts.len(),
            "replicas of one ensemble have the same blocks"
        );
        for (a, b) in self.sums.iter_mut().zip(&other.sums) {
            *a += b;
        }
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
    }

    /// Completed blocks as (sums, counts), for storing a partial ensemble.
    pub fn raw(&self) -> (&[f64], &[u64]) {
        (&self.sums, &self.counts)
    }

    /// A finished series from stored blocks.
    pub fn from_raw(
        dim: usize,
        block_len: u64,
        max_blocks: usize,
        sums: Vec<f64>,
        counts: Vec<u64>,
    ) -> Self {
        assert_eq!(sums.len(), dim * counts.len());
        BlockedSeries {
            dim,
            block_len,
            max_blocks,
            cur: vec![0.0; dim],
            cur_n: 0,
            sums,
            counts,
        }
    }
}

impl Pool {
    /// An empty pool for an ensemble of `n_total` replicas, shaped like `template`.
    pub fn new(template: &SeriesSet, n_total: u64) -> Self {
        Pool {
            n_total,
            parts: vec![Vec::new(); template.parts.len()],
            template: template.clone(),
        }
    }

    fn level(&self, part: usize, blocks_per_replica: usize) -> u32 {
        let cap = self.template.parts[part].max_blocks.max(2) as u64;
        let b = blocks_per_replica.max(1) as u64;
        (0..64)
            .find(|&l| self.n_total.div_ceil(1u64 << l) * b <= cap)
            .unwrap_or(63)
    }

    /// Add replica r's finished series (replicas may come in any order).
    pub fn add_replica(&mut self, r: u64, s: &SeriesSet) {
        for (p, part) in s.parts.iter().enumerate() {
            self.parts[p].push(PoolItem {
                start: r,
                end: r + 1,
                series: part.clone(),
            });
            self.compact(p);
        }
    }

    /// Merge another pool of the same ensemble (disjoint replicas).
    pub fn merge(&mut self, other: &Pool) {
        for p in 0..self.parts.len() {
            self.parts[p].extend(other.parts[p].iter().cloned());
            self.compact(p);
        }
    }

    /// Sum every complete group of single replicas, in replica order.
    fn compact(&mut self, p: usize) {
        self.parts[p].sort_by_key(|it| it.start);
        let Some(nb) = self.parts[p]
            .iter()
            .find(|it| it.end == it.start + 1)
            .map(|it| it.series.n_blocks())
        else {
            return;
        };
        let level = self.level(p, nb);
        let size = 1u64 << level;
        if size == 1 {
            return;
        }
        let n = self.n_total;
        let items = std::mem::take(&mut self.parts[p]);
        let mut out: Vec<PoolItem> = Vec::with_capacity(items.len());
        let mut i = 0;
        while i < items.len() {
            let it = &items[i];
            let g = it.start >> level;
            let (g0, g1) = (g * size, ((g + 1) * size).min(n));
            // A run of singles r = g0, g0+1, ..., g1-1 becomes one group item.
            let run = (g1 - g0) as usize;
            let complete = it.start == g0
                && it.end == it.start + 1
                && i + run <= items.len()
                && (0..run).all(|k| {
                    let x = &items[i + k];
                    x.start == g0 + k as u64 && x.end == x.start + 1
                });
            if complete {
                let mut acc = items[i].series.clone();
                for x in &items[i + 1..i + run] {
                    acc.add_blocks(&x.series);
                }
                out.push(PoolItem {
                    start: g0,
                    end: g1,
                    series: acc,
                });
                i += run;
            } else {
                out.push(it.clone());
                i += 1;
            }
        }
        self.parts[p] = out;
    }

    /// Replicas held, as sorted half-open ranges.
    pub fn replicas(&self) -> Vec<(u64, u64)> {
        let mut v: Vec<(u64, u64)> = self
            .parts
            .first()
            .map(|items| items.iter().map(|it| (it.start, it.end)).collect())
            .unwrap_or_default();
        v.sort_unstable();
        v
    }

    /// The merged series: groups (and, for a partial ensemble, the singles and
    /// partial groups, each summed in replica order) concatenated in order.
    pub fn finish(&self) -> SeriesSet {
        let mut out = self.template.clone();
        for (p, items) in self.parts.iter().enumerate() {
            let t = &self.template.parts[p];
            let level = items
                .iter()
                .find(|it| it.end == it.start + 1)
                .map(|it| self.level(p, it.series.n_blocks()))
                .unwrap_or(0);
            let mut sums = Vec::new();
            let mut counts = Vec::new();
            let mut i = 0;
            while i < items.len() {
                // Singles of one (incomplete) group are summed for a partial result.
                let mut acc = items[i].series.clone();
                let single = items[i].end == items[i].start + 1;
                let g = items[i].start >> level;
                i += 1;
                while single
                    && i < items.len()
                    && items[i].end == items[i].start + 1
                    && items[i].start >> level == g
                {
                    acc.add_blocks(&items[i].series);
                    i += 1;
                }
                sums.extend_from_slice(&acc.sums);
                counts.extend_from_slice(&acc.counts);
            }
            out.parts[p] = BlockedSeries::from_raw(t.dim, t.block_len, usize::MAX, sums, counts);
        }
        out
    }
}

/// Checkpoint state. A series is restored into one the plan built (same
/// dimension and block length), so a stored series of another plan is refused.
impl BlockedSeries {
    pub fn save(&self, w: &mut Enc) {
        w.usize(self.dim);
        w.u64(self.block_len);
        w.usize(self.max_blocks);
        w.f64s(&self.cur);
        w.u64(self.cur_n);
        w.f64s(&self.sums);
        w.u64s(&self.counts);
    }

    pub fn load(&mut self, r: &mut Dec) -> Result<()> {
        r.expect_u64(self.dim as u64, "series dimension")?;
        r.expect_u64(self.block_len, "block length")?;
        self.max_blocks = r.usize()?;
        r.f64s_into(&mut self.cur, "open block")?;
        self.cur_n = r.u64()?;
        self.sums = r.f64s()?;
        self.counts = r.u64s()?;
        if self.sums.len() != self.dim * self.counts.len() {
            return Err(Error::input(
                "its state does not fit this scene's plan (block sums and counts disagree)",
            ));
        }
        Ok(())
    }
}

impl SeriesSet {
    pub fn save(&self, w: &mut Enc) {
        w.usize(self.parts.len());
        self.parts.iter().for_each(|p| p.save(w));
    }

    pub fn load(&mut self, r: &mut Dec) -> Result<()> {
        r.expect_u64(self.parts.len() as u64, "number of bins")?;
        self.parts.iter_mut().try_for_each(|p| p.load(r))
    }
}

impl Pool {
    pub fn save(&self, w: &mut Enc) {
        w.u64(self.n_total);
        w.usize(self.parts.len());
        for items in &self.parts {
            w.usize(items.len());
            for it in items {
                w.u64(it.start);
                w.u64(it.end);
                it.series.save(w);
            }
        }
    }

    /// Restore into an empty pool of the plan (`Pool::new`).
    pub fn load(&mut self, r: &mut Dec) -> Result<()> {
        r.expect_u64(self.n_total, "ensemble size")?;
        r.expect_u64(self.parts.len() as u64, "number of bins")?;
        for (p, items) in self.parts.iter_mut().enumerate() {
            let n = r.usize()?;
            items.clear();
            for _ in 0..n {
                let (start, end) = (r.u64()?, r.u64()?);
                let mut series = self.template.parts[p].clone();
                series.load(r)?;
                items.push(PoolItem { start, end, series });
            }
        }
        Ok(())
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
