//! Kinetic coefficients Lambda(q) of overdamped Fourier-space Langevin dynamics
//! (PHYSICS.md §4). A model asks for the mobility of a field direction; it never
//! hard-codes one.

use crate::scene::{Dynamics, KineticsKind};

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kinetics {
    /// Free draining: Lambda = 1/zeta.
    Rouse { friction: f64 },
    /// Solvent of viscosity eta on both sides, Oseen tensor restricted to the plane.
    Zimm { viscosity: f64 },
    /// Frey–Nelson eq. 2.39b: Lambda = L0 + 1/(4 eta q), L0 = 1/zeta.
    Crossover { friction: f64, viscosity: f64 },
}

/// Which direction a displacement field moves in, relative to q.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Out of the plane (height).
    Normal,
    /// In the plane, along q.
    Longitudinal,
    /// In the plane, perpendicular to q.
    Transverse,
}

impl Kinetics {
    pub fn from_scene(d: &Dynamics) -> Self {
        match d.kinetics {
            KineticsKind::Rouse => Kinetics::Rouse {
                friction: d.friction.unwrap(),
            },
            KineticsKind::Zimm => Kinetics::Zimm {
                viscosity: d.viscosity.unwrap(),
            },
            KineticsKind::RouseZimm => Kinetics::Crossover {
                friction: d.friction.unwrap(),
                viscosity: d.viscosity.unwrap(),
            },
        }
    }

    /// Mobility Lambda(q) for motion in `dir` at wave number q > 0.
    pub fn mobility(&self, dir: Direction, q: f64) -> f64 {
        let zimm = |eta: f64| match dir {
            Direction::Normal | Direction::Longitudinal => 1.0 / (4.0 * eta * q),
            Direction::Transverse => 1.0 / (2.0 * eta * q),
        };
        match *self {
            Kinetics::Rouse { friction } => 1.0 / friction,
            Kinetics::Zimm { viscosity } => zimm(viscosity),
            Kinetics::Crossover {
                friction,
                viscosity,
            } => 1.0 / friction + zimm(viscosity),
        }
    }

    /// Crossover wave number k_h = 1/(4 eta L0) (only for the crossover kinetics).
    pub fn crossover_q(&self) -> Option<f64> {
        match *self {
            Kinetics::Crossover {
                friction,
                viscosity,
            } => Some(friction / (4.0 * viscosity)),
            _ => None,
        }
    }

    pub fn describe(&self) -> String {
        match *self {
            Kinetics::Rouse { friction } => {
                format!("Rouse, Lambda = 1/zeta = {:.4e}", 1.0 / friction)
            }
            Kinetics::Zimm { viscosity } => {
                format!("Zimm, Lambda = 1/(4 eta q), eta = {viscosity:.4e}")
            }
            Kinetics::Crossover {
                friction,
                viscosity,
            } => format!(
                "Rouse+Zimm crossover, Lambda = {:.4e} + 1/(4 eta q), eta = {viscosity:.4e}, k_h = {:.4e}",
                1.0 / friction,
                friction / (4.0 * viscosity)
            ),
        }
    }
}
