//! The summary a user reads after a run: from the reduced sections only.

use crate::ensemble::Outcome;
use crate::observe::Section;
use crate::plan::Plan;

pub fn summary(plan: &Plan, out: &Outcome, path: &str) -> String {
    let s = &plan.scene;
    let mut r = format!(
        "flicker {}: scene {} — {} on {}x{}, {} kinetics, integrator {} ({}), replicas {}..{} of seed {}\n\n",
        crate::VERSION,
        s.name,
        plan.model.name(),
        s.box_.n,
        s.box_.n,
        s.dynamics.kinetics.name(),
        plan.integrator.name(),
        match plan.stepping {
            crate::plan::Stepping::Independent => "independent draws",
            crate::plan::Stepping::Jump => "exact jumps",
            crate::plan::Stepping::EveryDt => "every dt",
        },
        out.replicas.start,
        out.replicas.end,
        s.run.seed
    );
    for sec in &out.sections {
        r += &sec.report;
        r += "\n";
    }
    r += &format!(
        "z = (measured - theory)/error; |z| <~ 2 in most bins and chi^2/bin ~ 1 mean agreement.\n{:.3e} mode-updates in {:.2} s ({:.3e} per second). Wrote {path} and the figure beside it (.svg)\n",
        out.mode_updates as f64,
        out.wall_seconds,
        out.mode_updates as f64 / out.wall_seconds.max(1e-9)
    );
    r
}

/// Theory tables for `flicker theory`.
pub fn theory_table(plan: &Plan, sections: &[Section], path: &str) -> String {
    let mut r = format!(
        "theory for scene {} ({})\n",
        plan.scene.name,
        plan.model.name()
    );
    for sec in sections {
        let q = sec.f64("q").unwrap_or(&[]);
        if let Some(s) = sec.f64("S_theory") {
            r += &format!("{:>12} {:>12}\n", "q", "S_theory");
            for i in crate::observe::rows_to_show(q.len(), 24) {
                r += &format!("{:>12.5e} {:>12.5e}\n", q[i], s[i]);
            }
        }
        if let Some(rate) = sec.f64("rate_theory") {
            r += &format!("{:>12} {:>12}\n", "q", "rate_theory");
            for i in crate::observe::rows_to_show(q.len(), 24) {
                r += &format!("{:>12.5e} {:>12.5e}\n", q[i], rate[i]);
            }
        }
    }
    r += &format!("Wrote {path}\n");
    r
}
