//! Acceptance of a Metropolis-adjusted sampler (`mala`, `hmc`), `/sampler` in the
//! file, and of a Langevin scene's HMC presampling (`run.presample`),
//! `/presample`. The counts are per replica and live in the accumulator (not in the
//! shared integrator), so they go through checkpoints, slices and `flicker merge`
//! like every other observable, and do not depend on the thread count.
//!
//! Each observation pushes the fraction of the moves since the previous one that
//! were accepted; the observer shares the spectrum's cadence, so every sample
//! covers the same number of moves and the mean is the overall acceptance rate.

use super::{Accumulator, Data, ObserverSpec, Section, SeriesSet, SeriesShape};
use crate::checkpoint::codec::{Dec, Enc};
use crate::error::Result;
use crate::integrate::Fields;

pub struct SamplerSpec {
    pub every: u64,
    pub sampler: &'static str,
    /// Moves per proposal (HMC: leapfrog steps per trajectory), for the report.
    pub steps_per_move: u64,
}

/// Accepted and proposed moves since the last observation: of the run's
/// sampler, or (`presample`) of the presampling before it.
struct AcceptanceAcc {
    series: SeriesSet,
    presample: bool,
    accepted: u64,
    proposed: u64,
}

impl AcceptanceAcc {
    fn new(series: SeriesSet, presample: bool) -> Self {
        AcceptanceAcc {
            series,
            presample,
            accepted: 0,
            proposed: 0,
        }
    }
}

impl Accumulator for AcceptanceAcc {
    fn after_advance(&mut self, accepted: u64, proposed: u64) {
        if !self.presample {
            self.accepted += accepted;
            self.proposed += proposed;
        }
    }
    fn after_presample(&mut self, accepted: u64, proposed: u64) {
        if self.presample {
            self.accepted += accepted;
            self.proposed += proposed;
        }
    }
    fn observe(&mut self, _x: &Fields) {
        if self.proposed > 0 {
            let f = self.accepted as f64 / self.proposed as f64;
            self.series.parts[0].push(&[f]);
        }
        self.accepted = 0;
        self.proposed = 0;
    }
    fn finish(self: Box<Self>) -> SeriesSet {
        let mut s = self.series;
        s.finish();
        s
    }
    fn save(&self, w: &mut Enc) {
        self.series.save(w);
        w.u64(self.accepted);
        w.u64(self.proposed);
    }
    fn load(&mut self, r: &mut Dec) -> Result<()> {
        self.series.load(r)?;
        self.accepted = r.u64()?;
        self.proposed = r.u64()?;
        Ok(())
    }
}

impl ObserverSpec for SamplerSpec {
    fn name(&self) -> &'static str {
        "sampler"
    }
    fn every(&self) -> u64 {
        self.every
    }
    fn needs_dynamics(&self) -> bool {
        false
    }
    fn start(&self) -> Box<dyn Accumulator + '_> {
        Box::new(AcceptanceAcc::new(self.empty(), false))
    }
    fn shapes(&self) -> Vec<SeriesShape> {
        // Acceptance fractions of successive intervals are nearly independent:
        // blocks of 16 observations are ample.
        vec![SeriesShape::new(1, &[16], 1 << 16)]
    }
    fn reduce(&self, series: &SeriesSet) -> Section {
        let (mut sec, rate, err) = acceptance_section("sampler", series);
        let moves = series.n_samples() * self.every;
        sec.attrs.push(("proposed".into(), moves as f64));
        sec.string_attrs
            .push(("sampler".into(), self.sampler.to_string()));
        sec.report = format!(
            "Sampler {}: acceptance rate {rate:.4} +- {err:.1e} over {moves} proposals ({} step(s) of dt each)\n",
            self.sampler, self.steps_per_move
        );
        sec
    }
    fn theory(&self) -> Section {
        Section::new("sampler")
    }
    fn memory_bytes(&self) -> usize {
        8 * (1 << 16)
    }
    fn describe(&self) -> String {
        format!(
            "sampler acceptance of {}: counted every move, reported every {} steps",
            self.sampler, self.every
        )
    }
}

/// The acceptance of `run.presample`'s HMC trajectories: one sample per
/// replica (its accepted fraction), taken at the run's last step, so the
/// error comes from the spread over replicas.
pub struct PresampleSpec {
    /// The run's steps: the one observation is at the end.
    pub every: u64,
    pub trajectories: u64,
    pub dt: f64,
    pub steps: u64,
}

impl ObserverSpec for PresampleSpec {
    fn name(&self) -> &'static str {
        "presample"
    }
    fn every(&self) -> u64 {
        self.every
    }
    fn needs_dynamics(&self) -> bool {
        false
    }
    fn start(&self) -> Box<dyn Accumulator + '_> {
        Box::new(AcceptanceAcc::new(self.empty(), true))
    }
    fn shapes(&self) -> Vec<SeriesShape> {
        // One sample per replica; replicas are independent.
        vec![SeriesShape::new(1, &[1], 1 << 16)]
    }
    fn reduce(&self, series: &SeriesSet) -> Section {
        let (mut sec, rate, err) = acceptance_section("presample", series);
        let replicas = series.n_samples();
        sec.attrs
            .push(("trajectories".into(), self.trajectories as f64));
        sec.attrs.push(("dt".into(), self.dt));
        sec.attrs.push(("steps".into(), self.steps as f64));
        sec.report = format!(
            "Presampling: {} hmc trajectories of {} x {:e} per replica accepted {rate:.4} +- {err:.1e} (over {replicas} replicas)\n",
            self.trajectories, self.steps, self.dt
        );
        sec
    }
    fn theory(&self) -> Section {
        Section::new("presample")
    }
    fn memory_bytes(&self) -> usize {
        8 * (1 << 16)
    }
    fn describe(&self) -> String {
        format!(
            "presampling acceptance: {} hmc trajectories of {} x {:e} per replica, recorded once",
            self.trajectories, self.steps, self.dt
        )
    }
}

/// The group `name` with the mean acceptance of the series and its error, as
/// attributes and as the dataset `acceptance` = [rate, err]; (section, rate, err).
fn acceptance_section(name: &str, series: &SeriesSet) -> (Section, f64, f64) {
    let mut sec = Section::new(name);
    let (m, e) = series.parts[0].mean_err();
    let (rate, err) = (m[0], e[0]);
    sec.attrs.push(("acceptance".into(), rate));
    sec.attrs.push(("acceptance_err".into(), err));
    sec.datasets
        .push(("acceptance".into(), Data::F64(vec![rate, err])));
    (sec, rate, err)
}
