//! One named mode of a multi-field model (the two-sheet model's thickness and
//! centre) as one HDF5 group: its static spectrum S(q) and its relaxation
//! rate(q) from the time correlation, measured by the shared spectrum and
//! correlation observers, each at its own cadence, and written side by side.

use super::{Accumulator, Data, ObserverSpec, Section, SeriesSet, SeriesShape};
use crate::checkpoint::codec::{Dec, Enc};
use crate::error::Result;
use crate::integrate::Fields;

pub struct ModeSpec {
    pub group: String,
    /// The spectrum and/or correlation observer of this mode.
    pub parts: Vec<Box<dyn ObserverSpec>>,
    /// The greatest common divisor of the parts' cadences: this observer's cadence.
    every: u64,
    /// Series parts (bins) each sub-observer contributes, in order.
    widths: Vec<usize>,
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 { a } else { gcd(b, a % b) }
}

impl ModeSpec {
    pub fn new(group: &str, parts: Vec<Box<dyn ObserverSpec>>) -> Self {
        assert!(!parts.is_empty());
        let every = parts.iter().map(|p| p.every()).fold(0, gcd);
        let widths = parts
            .iter()
            .map(|p| p.shapes().iter().map(|s| s.lens.len()).sum())
            .collect();
        ModeSpec {
            group: group.into(),
            parts,
            every,
            widths,
        }
    }

    fn split(&self, s: &SeriesSet) -> Vec<SeriesSet> {
        let mut out = Vec::new();
        let mut at = 0;
        for &w in &self.widths {
            out.push(SeriesSet {
                parts: s.parts[at..at + w].to_vec(),
            });
            at += w;
        }
        out
    }

    /// The parts' sections as one group: the first part's datasets as they are, the
    /// later parts' without the shared `q`, `modes`, `bins` and `component`, and
    /// their block bookkeeping prefixed with `rate_`.
    fn merge(&self, secs: Vec<Section>) -> Section {
        let mut out = Section::new(&self.group);
        for (i, s) in secs.into_iter().enumerate() {
            for (name, d) in s.datasets {
                if i > 0 && (name == "q" || name == "modes") {
                    continue;
                }
                let name = if i > 0 && (name == "blocks" || name == "block_len") {
                    format!("rate_{name}")
                } else {
                    name
                };
                out.datasets.push((name, d));
            }
            out.attrs.extend(s.attrs);
            for (k, v) in s.string_attrs {
                if !out.string_attrs.iter().any(|(n, _)| *n == k) {
                    out.string_attrs.push((k, v));
                }
            }
            if !s.report.is_empty() {
                out.report += &format!("[{}] {}", self.group, s.report);
            }
            out.z.extend(s.z);
        }
        out
    }
}

struct ModeAcc<'a> {
    spec: &'a ModeSpec,
    accs: Vec<Box<dyn Accumulator + 'a>>,
    /// Observations so far: this one is at step count * every.
    count: u64,
}

impl Accumulator for ModeAcc<'_> {
    fn before_advance(
        &mut self,
        integrator: &dyn crate::integrate::Integrator,
        gap: crate::integrate::Gap,
        noise: &crate::noise::Noise,
    ) {
        for a in &mut self.accs {
            a.before_advance(integrator, gap, noise);
        }
    }
    fn observe(&mut self, x: &Fields) {
        self.count += 1;
        let step = self.count * self.spec.every;
        for (a, p) in self.accs.iter_mut().zip(&self.spec.parts) {
            if step.is_multiple_of(p.every()) {
                a.observe(x);
            }
        }
    }
    fn finish(self: Box<Self>) -> SeriesSet {
        let mut parts = Vec::new();
        for a in self.accs {
            parts.extend(a.finish().parts);
        }
        SeriesSet { parts }
    }
    fn save(&self, w: &mut Enc) {
        w.u64(self.count);
        for a in &self.accs {
            a.save(w);
        }
    }
    fn load(&mut self, r: &mut Dec) -> Result<()> {
        self.count = r.u64()?;
        for a in &mut self.accs {
            a.load(r)?;
        }
        Ok(())
    }
}

impl ObserverSpec for ModeSpec {
    fn name(&self) -> &'static str {
        "mode"
    }
    fn every(&self) -> u64 {
        self.every
    }
    fn needs_dynamics(&self) -> bool {
        self.parts.iter().any(|p| p.needs_dynamics())
    }
    fn start(&self) -> Box<dyn Accumulator + '_> {
        Box::new(ModeAcc {
            spec: self,
            accs: self.parts.iter().map(|p| p.start()).collect(),
            count: 0,
        })
    }
    fn shapes(&self) -> Vec<SeriesShape> {
        self.parts.iter().flat_map(|p| p.shapes()).collect()
    }
    fn reduce(&self, series: &SeriesSet) -> Section {
        let secs = self
            .parts
            .iter()
            .zip(self.split(series))
            .map(|(p, s)| p.reduce(&s))
            .collect();
        self.merge(secs)
    }
    fn theory(&self) -> Section {
        self.merge(self.parts.iter().map(|p| p.theory()).collect())
    }
    fn memory_bytes(&self) -> usize {
        self.parts.iter().map(|p| p.memory_bytes()).sum()
    }
    fn describe(&self) -> String {
        format!(
            "{} mode: {}",
            self.group,
            self.parts
                .iter()
                .map(|p| p.describe())
                .collect::<Vec<_>>()
                .join("; ")
        )
    }
}

/// A dataset of a section by name (for tests and reports).
pub fn dataset<'s>(sec: &'s Section, name: &str) -> Option<&'s Data> {
    sec.datasets.iter().find(|(n, _)| n == name).map(|(_, d)| d)
}
