//! The ensemble: replicas in parallel (rayon), each with its own noise stream,
//! reduced in replica order so the result is the same for any thread count.

use crate::error::{Error, Result};
use crate::integrate::{Fields, Gap};
use crate::noise::Noise;
use crate::observe::{Pool, Section, SeriesSet};
use crate::plan::{Plan, Stepping};
use crate::scene::Initial;
use indicatif::ProgressBar;
use rayon::prelude::*;
use std::ops::Range;

/// Results of a run: one merged series and one reduced section per observer.
pub struct Outcome {
    pub series: Vec<SeriesSet>,
    /// Per observer, the replicas' blocks in the canonical merge (what a slice of
    /// the ensemble stores for `flicker merge`).
    pub pools: Vec<Pool>,
    pub sections: Vec<Section>,
    pub replicas: Range<u64>,
    pub wall_seconds: f64,
    pub mode_updates: u64,
}

/// Run replicas `range` of the plan's ensemble.
pub fn run(plan: &Plan, range: Range<u64>, progress: &ProgressBar) -> Result<Outcome> {
    let start = std::time::Instant::now();
    let per_replica: Vec<Result<Vec<SeriesSet>>> = range
        .clone()
        .into_par_iter()
        .map(|r| run_replica(plan, r, progress))
        .collect();
    let n_total = plan.scene.run.replicas;
    let mut pools: Vec<Pool> = plan
        .observers
        .iter()
        .map(|o| Pool::new(&o.empty(), n_total))
        .collect();
    for (r, res) in range.clone().zip(per_replica) {
        let series = res?;
        for (pool, s) in pools.iter_mut().zip(&series) {
            pool.add_replica(r, s);
        }
    }
    let (merged, mut sections) = reduce(plan, &pools);
    sampler_section(plan, &mut sections);
    let n = range.end - range.start;
    Ok(Outcome {
        series: merged,
        pools,
        sections,
        replicas: range,
        wall_seconds: start.elapsed().as_secs_f64(),
        mode_updates: plan.mode_updates_per_replica() * n,
    })
}

/// Monte Carlo acceptance counters of the integrator (summed over this run's
/// replicas), as a `/sampler` section.
fn sampler_section(plan: &Plan, sections: &mut Vec<Section>) {
    let stats = plan.integrator.stats();
    if stats.is_empty() {
        return;
    }
    let mut sec = Section::new("sampler");
    let get = |k: &str| stats.iter().find(|(n, _)| n == k).map(|(_, v)| *v);
    sec.report = format!(
        "Sampler {}: {} of {} moves accepted (acceptance rate {:.4})\n",
        plan.integrator.name(),
        get("accepted").unwrap_or(0.0),
        get("proposed").unwrap_or(0.0),
        get("acceptance").unwrap_or(f64::NAN)
    );
    sec.attrs = stats;
    sections.push(sec);
}

/// Merged series and reduced sections of pools (one per observer).
pub fn reduce(plan: &Plan, pools: &[Pool]) -> (Vec<SeriesSet>, Vec<Section>) {
    let merged: Vec<SeriesSet> = pools.iter().map(|p| p.finish()).collect();
    let sections = plan
        .observers
        .iter()
        .zip(&merged)
        .map(|(o, s)| o.reduce(s))
        .collect();
    (merged, sections)
}

/// One replica from its start state through every observation.
pub fn run_replica(plan: &Plan, replica: u64, progress: &ProgressBar) -> Result<Vec<SeriesSet>> {
    let s = &plan.scene;
    let ms = &plan.modes;
    let mut noise = Noise::for_replica(s.run.seed, replica);
    let mut x = Fields::zeros(plan.model.components().len(), ms.len());
    let independent = plan.stepping == Stepping::Independent;
    if s.run.initial == Initial::Equilibrium || independent {
        plan.equilibrium.apply(&mut x, ms.n_complex, &mut noise);
    }
    if s.run.equilibration > 0 && !independent {
        plan.integrator
            .advance(&mut x, Gap::Steps(s.run.equilibration), &mut noise);
        check_finite(plan, &x, replica, s.run.equilibration, "equilibration")?;
    }
    let mut accs: Vec<_> = plan.observers.iter().map(|o| o.start()).collect();
    let mut prev = 0;
    for (t, mask) in plan.schedule() {
        let gap = if independent {
            Gap::Independent
        } else {
            Gap::Steps(t - prev)
        };
        for a in accs.iter_mut() {
            a.before_advance(plan.integrator.as_ref(), gap, &noise);
        }
        plan.integrator.advance(&mut x, gap, &mut noise);
        check_finite(plan, &x, replica, t, "run")?;
        if let Some(sl) = &plan.slaved {
            sl.apply(&mut x, &mut noise);
        }
        for (i, a) in accs.iter_mut().enumerate() {
            if mask & (1 << i) != 0 {
                a.observe(&x);
            }
        }
        progress.inc(t - prev);
        prev = t;
    }
    progress.inc(s.run.steps - prev);
    Ok(accs.into_iter().map(|a| a.finish()).collect())
}

/// Stops a run whose state is not finite or has grown past physical bounds: a
/// mode whose |x|^2 exceeds `plan.growth_limit` times its equilibrium variance
/// (far beyond any thermal fluctuation, even of a biased explicit scheme).
fn check_finite(plan: &Plan, x: &Fields, replica: u64, step: u64, phase: &str) -> Result<()> {
    let limit = plan.growth_limit;
    let mut bad = None;
    for (c, (f, iv)) in x.c.iter().zip(&plan.inv_var).enumerate() {
        if iv.is_empty() {
            continue;
        }
        // One pass; NaN fails the comparison too.
        if let Some(m) = f
            .iter()
            .zip(iv)
            .position(|(z, &w)| !(z.norm_sqr() * w <= limit))
        {
            bad = Some((c, m));
            break;
        }
    }
    let Some((c, m)) = bad else {
        return Ok(());
    };
    let ms = &plan.modes;
    let ratio = x.c[c][m].norm_sqr() * plan.inv_var[c][m];
    let what = if ratio.is_finite() {
        format!("grew past physical bounds (|x_q|^2 = {ratio:.3e} times its equilibrium variance)")
    } else {
        "blew up (non-finite)".to_string()
    };
    let rate = plan
        .ops
        .iter()
        .flat_map(|o| o.rates.iter())
        .cloned()
        .fold(0.0, f64::max);
    let cause = if plan.scene.dynamics.integrator.is_explicit() {
        format!(
            "rate*dt = {:.3e} of the stiffest mode is beyond the stability limit of {} (dt limit {:.4e})",
            rate * plan.scene.dynamics.dt,
            plan.integrator.name(),
            plan.dt_limit
        )
    } else {
        "floating-point range exceeded by the scene's parameters".to_string()
    };
    Err(Error::runtime(format!(
        "replica {replica}: field {} {what} by step {step} of the {phase} at mode k = {:?} (|q| = {:.4e}); likely cause: {cause}; no result file was written",
        plan.model.components()[c],
        ms.k[m],
        ms.q[m],
    )))
}
