//! Frey–Nelson dynamic scaling of the tethered sheet's intermediate scattering
//! function (seed 002, eq. 1.11; derivation in docs/tethered.md, "Dynamics").
//!
//! With S_hh ~ q^-(2 + 2 zeta), S_uu ~ q^-(2 + w) and a mobility Lambda ~ q^-y
//! (Rouse y = 0, Zimm y = 1), the rates go as q^z with z_h = 2 + 2 zeta - y and
//! z_u = 2 + w - y, the displacements as <dh^2> ~ t^(2 zeta/z_h), <du^2> ~ t^(w/z_u),
//! so S(k,t) = exp(-k^2 <d^2>/2) is a stretched exponential with
//!   alpha = 2 zeta/(2 + 2 zeta - y)   (k along the normal),
//!   beta  = w/(2 + w - y)             (k in the plane).
//! Harmonic sheet: zeta = 1, w = 0 (alpha = 1/2 Rouse, 2/3 Zimm; the in-plane
//! decay is algebraic, see [`inplane_power`]). Anomalous: zeta = 1 - eta_b/2,
//! w = eta_u = 2 - 2 eta_b.

use crate::kinetics::Kinetics;
use std::f64::consts::PI;

/// The SCSA value of eta_b (Le Doussal–Radzihovsky), for the anomalous column.
pub const ETA_B_SCSA: f64 = 0.821;

/// y in Lambda ~ q^-y: Rouse 0, Zimm 1; the Rouse+Zimm crossover has none.
pub fn mobility_exponent(kin: &Kinetics) -> Option<f64> {
    match kin {
        Kinetics::Rouse { .. } => Some(0.0),
        Kinetics::Zimm { .. } => Some(1.0),
        Kinetics::Crossover { .. } => None,
    }
}

/// Stretching exponent for momentum transfer along the normal.
pub fn alpha_normal(zeta: f64, y: f64) -> f64 {
    2.0 * zeta / (2.0 + 2.0 * zeta - y)
}

/// Stretching exponent for in-plane momentum transfer.
pub fn beta_inplane(w: f64, y: f64) -> f64 {
    w / (2.0 + w - y)
}

/// (harmonic, anomalous at eta_b) exponent for the normal (false) or in-plane (true) k.
pub fn exponents(inplane: bool, y: f64, eta_b: f64) -> (f64, f64) {
    if inplane {
        (beta_inplane(0.0, y), beta_inplane(2.0 - 2.0 * eta_b, y))
    } else {
        (alpha_normal(1.0, y), alpha_normal(1.0 - 0.5 * eta_b, y))
    }
}

/// Harmonic in-plane decay S(k,t) ~ t^-p of the infinite sheet for
/// 1/Gamma_u(q_max) << t << 1/Gamma_u(q_min): averaging (k.du)^2 over the
/// directions of q, <(khat.du)^2> = (kT/(2 pi)) (1/(2 mu + lambda) + 1/mu) int dq/q
/// (1 - e^{-Gamma t}), and Gamma ~ q^(2 - y) makes the integral (1/(2 - y)) ln t + const, so
///   p = k^2 kT (1/(2 mu + lambda) + 1/mu) / (4 pi (2 - y)).
/// (Seed 002: in time the decay is half as fast as in space for Rouse, as fast for Zimm.)
pub fn inplane_power(k: f64, kt: f64, mu: f64, lambda: f64, y: f64) -> f64 {
    k * k * kt * (1.0 / (2.0 * mu + lambda) + 1.0 / mu) / (4.0 * PI * (2.0 - y))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn harmonic_and_anomalous_exponents() {
        // Harmonic: Rouse 1/2, Zimm 2/3 (the fluid-membrane values: zeta = 1).
        assert!((exponents(false, 0.0, 0.821).0 - 0.5).abs() < 1e-15);
        assert!((exponents(false, 1.0, 0.821).0 - 2.0 / 3.0).abs() < 1e-15);
        assert_eq!(exponents(true, 0.0, 0.821).0, 0.0);
        // Seed 002 eq. 1.11 with zeta = 1 - eta_b/2, w = 2 - 2 eta_b.
        let (z, w) = (1.0 - 0.5 * 0.821, 2.0 - 2.0 * 0.821);
        assert!((exponents(false, 0.0, 0.821).1 - 2.0 * z / (2.0 + 2.0 * z)).abs() < 1e-15);
        assert!((exponents(false, 1.0, 0.821).1 - 2.0 * z / (1.0 + 2.0 * z)).abs() < 1e-15);
        assert!((exponents(true, 0.0, 0.821).1 - w / (2.0 + w)).abs() < 1e-15);
        assert!((exponents(true, 1.0, 0.821).1 - w / (1.0 + w)).abs() < 1e-15);
    }
}
