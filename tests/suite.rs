//! The integration tests, one module per topic, linked into one binary: eighteen
//! binaries each linking the library took most of CI's test build. `memory.rs`
//! stays apart because it installs a counting global allocator.
//! Run one topic with `cargo test --test suite tethered::`.

#[path = "common/mod.rs"]
mod common;

#[path = "area_constraint.rs"]
mod area_constraint;
#[path = "bad_input.rs"]
mod bad_input;
#[path = "checkpoint.rs"]
mod checkpoint;
#[path = "cylinder.rs"]
mod cylinder;
#[path = "director.rs"]
mod director;
#[path = "dispersion.rs"]
mod dispersion;
#[path = "extremes.rs"]
mod extremes;
#[path = "fdt.rs"]
mod fdt;
#[path = "fit.rs"]
mod fit;
#[path = "msd.rs"]
mod msd;
#[path = "noise_stats.rs"]
mod noise_stats;
#[path = "physics.rs"]
mod physics;
#[path = "reproducible.rs"]
mod reproducible;
#[path = "scattering.rs"]
mod scattering;
#[path = "split_merge.rs"]
mod split_merge;
#[path = "tethered.rs"]
mod tethered;
#[path = "tethered_anomalous_dynamics.rs"]
mod tethered_anomalous_dynamics;
#[path = "tethered_dynamic_exponent.rs"]
mod tethered_dynamic_exponent;
#[path = "tethered_dynamics.rs"]
mod tethered_dynamics;
#[path = "tradeoff.rs"]
mod tradeoff;
#[path = "two_sheet.rs"]
mod two_sheet;
