//! flicker: Fourier-space Langevin simulation of membrane fluctuations.
//!
//! The path of a run: scene file -> [`scene::Scene`] -> [`plan::Plan`] (fields,
//! integrator, observers) -> [`ensemble::run`] over replicas -> reduced
//! [`observe::Section`]s -> HDF5 ([`io::h5`]) and the summary ([`report`]).

// Tests written `!(x > 0.0)` are deliberate: unlike `x <= 0.0` they also catch NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod area;
pub mod checkpoint;
pub mod cli;
pub mod cylinder;
pub mod dispersion;
pub mod ensemble;
pub mod error;
pub mod fit;
pub mod grid;
pub mod integrate;
pub mod io;
pub mod kinetics;
pub mod linalg;
pub mod merge;
pub mod model;
pub mod noise;
pub mod observe;
pub mod plan;
pub mod plot;
pub mod realspace;
pub mod report;
pub mod scene;
pub mod tradeoff;

pub const VERSION: &str = env!("CARGO_PKG_VERSION");
