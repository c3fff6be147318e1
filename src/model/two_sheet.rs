//! Two flat sheets a mean distance d apart in one solvent (Frey–Nelson section 5,
//! Brochard–Lennon red-blood-cell flicker). docs/two-sheet.md derives everything here.
//!
//! Sheet 1 sits at z = +d/2, sheet 2 at z = -d/2; each has a height h_s and, when
//! its in-plane longitudinal motion costs energy (a tethered network, or a fluid
//! bilayer with a finite area compressibility), a longitudinal displacement
//! u_s = -i qhat.u_q (real in the same sense as the director model's phi_L). A
//! laterally incompressible fluid sheet has no u: its in-plane velocity is zero.
//!
//! Evolved components: thickness t = (h1 - h2)/2, centre c = (h1 + h2)/2 and, with
//! in-plane elasticity, us = (u1 + u2)/2, ud = (u1 - u2)/2. The mirror z -> -z maps
//! (t, us) to themselves and (c, ud) to minus themselves, so for identical sheets
//! the blocks are (t[, us]) and (c[, ud]); sheets that differ couple everything in
//! one block. Transverse phonons decouple from all of these at linear order and no
//! output needs them, so they are not modelled.

use super::{Block, Channel, Model};
use crate::kinetics::Kinetics;
use crate::linalg::{Mat, ou_propagators};
use crate::scene::{Scene, SheetKind, SheetSpec, TwoSheetSpec};

/// Hydrodynamic (Stokes) mobility in the sheet basis (h1, h2, u1, u2) for wave
/// number q, separation d, viscosity eta: superposed Oseen kernels of a force
/// sheet, G_zz = z0 (1 + q|z|) e^{-q|z|}, G_LL = z0 (1 - q|z|) e^{-q|z|},
/// G_Lz(z) = -z0 q z e^{-q|z|} (z from the force to the probe), z0 = 1/(4 eta q).
/// Permeation adds the bare mobility L0 of each sheet to its own h-h element.
pub fn sheet_mobility(q: f64, d: f64, eta: f64, l0: [f64; 2]) -> Mat {
    let z0 = 1.0 / (4.0 * eta * q);
    let x = q * d;
    let e = (-x).exp();
    let hh = z0 * (1.0 + x) * e;
    let uu = z0 * (1.0 - x) * e;
    let hu = z0 * x * e;
    // (h1, h2, u1, u2); M[u1, h2] = G_Lz(z1 - z2 = d) = -hu, M[u2, h1] = G_Lz(-d) = +hu.
    Mat::from_rows(&[
        &[z0 + l0[0], hh, 0.0, hu],
        &[hh, z0 + l0[1], -hu, 0.0],
        &[0.0, -hu, z0, uu],
        &[hu, 0.0, uu, z0],
    ])
}

/// (sinh x - x, sinh x + x) without cancellation at small x.
fn sinh_minus_plus_x(x: f64) -> (f64, f64) {
    let minus = if x < 0.5 {
        let x2 = x * x;
        // x^3/6 (1 + x^2/20 + x^4/840 + x^6/60480 + x^8/6652800)
        x * x2 / 6.0
            * (1.0 + x2 / 20.0 * (1.0 + x2 / 42.0 * (1.0 + x2 / 72.0 * (1.0 + x2 / 110.0))))
    } else {
        x.sinh() - x
    };
    (minus, x.sinh() + x)
}

/// Closed-form mobilities of the mirror sectors for identical sheets with bare
/// mobility L0 (0: impermeable), x = qd, z0 = 1/(4 eta q), e = e^{-x}:
/// even (t, us): M_tt = (z0 (1 - (1+x)e) + L0)/2, M_tu = z0 x e/2, M_uu = z0 (1 + (1-x)e)/2;
/// odd (c, ud): M_cc = (z0 (1 + (1+x)e) + L0)/2, M_cd = -z0 x e/2, M_dd = z0 (1 - (1-x)e)/2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sectors {
    pub tt: f64,
    pub tu: f64,
    pub uu: f64,
    pub cc: f64,
    pub cd: f64,
    pub dd: f64,
    /// Thickness mobility with the sheets laterally rigid (us held at rest):
    /// M_tt - M_tu^2/M_uu = z0 (sinh x - x)/(e^x + 1 - x) + L0/2.
    pub t_rigid: f64,
    /// Centre mobility with ud held at rest: z0 (sinh x + x)/(e^x - 1 + x) + L0/2.
    pub c_rigid: f64,
}

pub fn sectors(q: f64, d: f64, eta: f64, l0: f64) -> Sectors {
    let z0 = 1.0 / (4.0 * eta * q);
    let x = q * d;
    let e = (-x).exp();
    let (sm, sp) = sinh_minus_plus_x(x);
    // 1 - (1+x)e^{-x} = e^{-x}(e^x - 1 - x), and e^x - 1 - x = expm1(x) - x (series below 0.5).
    let em1x = if x < 0.5 {
        let mut term = x * x / 2.0;
        let mut s = 0.0;
        for k in 3..20 {
            s += term;
            term *= x / k as f64;
        }
        s
    } else {
        x.exp_m1() - x
    };
    let (t_rigid, c_rigid) = if x > 700.0 {
        (0.5 * z0, 0.5 * z0)
    } else {
        // e^x + 1 - x = (e^x - 1 - x) + 2; e^x - 1 + x = (e^x - 1 - x) + 2x.
        (z0 * sm / (em1x + 2.0), z0 * sp / (em1x + 2.0 * x))
    };
    Sectors {
        tt: 0.5 * (z0 * e * em1x + l0),
        tu: 0.5 * z0 * x * e,
        uu: 0.5 * z0 * (1.0 + (1.0 - x) * e),
        cc: 0.5 * (z0 * (1.0 + (1.0 + x) * e) + l0),
        cd: -0.5 * z0 * x * e,
        dd: 0.5 * z0 * (1.0 - (1.0 - x) * e),
        t_rigid: t_rigid + 0.5 * l0,
        c_rigid: c_rigid + 0.5 * l0,
    }
}

/// Lubrication (squeeze-flow) limit of the laterally rigid thickness mobility:
/// Poiseuille flow between no-slip walls, q^2 d^3/(48 eta) (docs/two-sheet.md).
pub fn squeeze_flow_mobility(q: f64, d: f64, eta: f64) -> f64 {
    q * q * d.powi(3) / (48.0 * eta)
}

/// Height energy per sheet E(q) = sigma q^2 + kappa q^4.
fn bend(s: &SheetSpec, q: f64) -> f64 {
    let q2 = q * q;
    s.tension * q2 + s.kappa * q2 * q2
}

/// Which of the four basis fields (t, c, us, ud) are evolved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Layout {
    /// Both sheets laterally incompressible: t, c.
    Heights,
    /// Both sheets with in-plane elasticity: t, c, us, ud.
    WithInPlane,
}

#[derive(Clone, Debug)]
pub struct TwoSheet {
    pub spec: TwoSheetSpec,
    pub kt: f64,
    layout: Layout,
    /// Mirror-symmetric sheets: the sectors decouple.
    identical: bool,
    names: Vec<&'static str>,
}

/// Mobility law of one scene: hydrodynamic (viscosity) or free draining, and the
/// bare mobility of each sheet.
#[derive(Clone, Copy, Debug)]
struct Law {
    eta: Option<f64>,
    l0: [f64; 2],
}

impl TwoSheet {
    pub fn from_scene(s: &Scene) -> Self {
        let spec = s
            .membrane
            .two_sheet
            .expect("validated: two-sheet keys present");
        let [a, b] = spec.sheets;
        let layout = match (a.longitudinal_modulus(), b.longitudinal_modulus()) {
            (None, None) => Layout::Heights,
            _ => Layout::WithInPlane,
        };
        let identical = a == b;
        let names = match layout {
            Layout::Heights => vec!["t", "c"],
            Layout::WithInPlane => vec!["t", "c", "us", "ud"],
        };
        TwoSheet {
            spec,
            kt: s.membrane.kt,
            layout,
            identical,
            names,
        }
    }

    fn law(&self, kin: &Kinetics) -> Law {
        let l0 = |f: Option<f64>| f.map_or(0.0, |z| 1.0 / z);
        let [a, b] = self.spec.sheets;
        match *kin {
            Kinetics::Zimm { viscosity } | Kinetics::Crossover { viscosity, .. } => Law {
                eta: Some(viscosity),
                l0: [l0(a.friction), l0(b.friction)],
            },
            Kinetics::Rouse { .. } => Law {
                eta: None,
                l0: [l0(a.friction), l0(b.friction)],
            },
        }
    }

    /// Full mobility in the (t, c, us, ud) basis, or (t, c) for incompressible
    /// sheets (in-plane velocities eliminated by the Schur complement).
    fn basis_mobility(&self, q: f64, kin: &Kinetics) -> Mat {
        let law = self.law(kin);
        let m = match law.eta {
            Some(eta) => sheet_mobility(q, self.spec.separation, eta, law.l0),
            // Free draining: every field moves with its own sheet's 1/zeta.
            None => Mat::diag(&[law.l0[0], law.l0[1], law.l0[0], law.l0[1]]),
        };
        // x = P^-1 y, y = (h1, h2, u1, u2): M_x = P^-1 M P^-T.
        let pinv = Mat::from_rows(&[
            &[0.5, -0.5, 0.0, 0.0],
            &[0.5, 0.5, 0.0, 0.0],
            &[0.0, 0.0, 0.5, 0.5],
            &[0.0, 0.0, 0.5, -0.5],
        ]);
        let mx = pinv.mul(&m).mul(&pinv.transpose());
        match self.layout {
            Layout::WithInPlane => mx,
            Layout::Heights => {
                // u velocities held at zero: M_hh - M_hu M_uu^-1 M_uh.
                let uu = Mat::from_rows(&[&[mx.a[2][2], mx.a[2][3]], &[mx.a[3][2], mx.a[3][3]]]);
                let inv = uu
                    .spd_inverse()
                    .expect("in-plane mobility is positive definite");
                let mut out = Mat::zeros(2);
                for i in 0..2 {
                    for j in 0..2 {
                        let mut s = mx.a[i][j];
                        for k in 0..2 {
                            for l in 0..2 {
                                s -= mx.a[i][2 + k] * inv.a[k][l] * mx.a[2 + l][j];
                            }
                        }
                        out.a[i][j] = s;
                    }
                }
                // Exactly symmetric, whatever the rounding.
                let o = 0.5 * (out.a[0][1] + out.a[1][0]);
                out.a[0][1] = o;
                out.a[1][0] = o;
                out
            }
        }
    }

    /// Energy in the same basis: sum_s E_s |h_s|^2 + B_s q^2 |u_s|^2 with
    /// h1 = t + c, h2 = c - t, u1 = us + ud, u2 = us - ud.
    fn basis_energy(&self, q: f64) -> Mat {
        let [a, b] = self.spec.sheets;
        let (e1, e2) = (bend(&a, q), bend(&b, q));
        let mut m = Mat::zeros(self.names.len());
        m.a[0][0] = e1 + e2;
        m.a[1][1] = e1 + e2;
        m.a[0][1] = e1 - e2;
        m.a[1][0] = e1 - e2;
        if self.layout == Layout::WithInPlane {
            let q2 = q * q;
            // A fluid sheet without stretching in a mixed pair is refused by the scene,
            // so both moduli exist here.
            let b1 = a.longitudinal_modulus().unwrap_or(0.0) * q2;
            let b2 = b.longitudinal_modulus().unwrap_or(0.0) * q2;
            m.a[2][2] = b1 + b2;
            m.a[3][3] = b1 + b2;
            m.a[2][3] = b1 - b2;
            m.a[3][2] = b1 - b2;
        }
        m
    }

    fn block_comps(&self) -> Vec<Vec<usize>> {
        match (self.identical, self.layout) {
            (true, Layout::Heights) => vec![vec![0], vec![1]],
            (true, Layout::WithInPlane) => vec![vec![0, 2], vec![1, 3]],
            (false, Layout::Heights) => vec![vec![0, 1]],
            (false, Layout::WithInPlane) => vec![vec![0, 1, 2, 3]],
        }
    }

    fn sub(m: &Mat, comps: &[usize]) -> Mat {
        let mut s = Mat::zeros(comps.len());
        for (i, &a) in comps.iter().enumerate() {
            for (j, &b) in comps.iter().enumerate() {
                s.a[i][j] = m.a[a][b];
            }
        }
        s
    }

    /// Sector mobilities from the closed forms (identical sheets).
    fn closed_sectors(&self, q: f64, kin: &Kinetics) -> Sectors {
        let law = self.law(kin);
        match law.eta {
            Some(eta) => sectors(q, self.spec.separation, eta, law.l0[0]),
            None => {
                let h = 0.5 * law.l0[0];
                Sectors {
                    tt: h,
                    tu: 0.0,
                    uu: h,
                    cc: h,
                    cd: 0.0,
                    dd: h,
                    t_rigid: h,
                    c_rigid: h,
                }
            }
        }
    }

    /// Closed-form (E, Lambda) of a 2x2 mirror sector of identical sheets
    /// (`odd`: the centre sector), height first.
    fn sector_2x2(&self, q: f64, odd: bool, kin: &Kinetics) -> ([f64; 2], [[f64; 2]; 2]) {
        let s = self.spec.sheets[0];
        let sc = self.closed_sectors(q, kin);
        let e = [
            2.0 * bend(&s, q),
            2.0 * s.longitudinal_modulus().unwrap_or(0.0) * q * q,
        ];
        let m = if odd {
            [[sc.cc, sc.cd], [sc.cd, sc.dd]]
        } else {
            [[sc.tt, sc.tu], [sc.tu, sc.uu]]
        };
        (e, m)
    }

    /// Closed-form rate(s) of the thickness (`odd` = false) or centre mode of
    /// identical sheets, ascending.
    pub fn mode_rates(&self, q: f64, odd: bool, kin: &Kinetics) -> Vec<f64> {
        let s = self.spec.sheets[0];
        let sc = self.closed_sectors(q, kin);
        if self.layout == Layout::Heights {
            let m = if odd { sc.c_rigid } else { sc.t_rigid };
            return vec![2.0 * bend(&s, q) * m];
        }
        let (e, m) = self.sector_2x2(q, odd, kin);
        // Lambda E = [[m00 e0, m01 e1], [m10 e0, m11 e1]].
        let tr = m[0][0] * e[0] + m[1][1] * e[1];
        let det = (m[0][0] * m[1][1] - m[0][1] * m[1][0]) * e[0] * e[1];
        let half = 0.5 * tr;
        let fast = half + (half * half - det).max(0.0).sqrt();
        vec![det / fast, fast]
    }

    /// Which block holds component c, and its position there.
    fn locate(&self, c: usize) -> (usize, usize) {
        for (b, comps) in self.block_comps().iter().enumerate() {
            if let Some(i) = comps.iter().position(|&x| x == c) {
                return (b, i);
            }
        }
        unreachable!("component {c} is in no block")
    }

    pub fn thickness(&self) -> usize {
        0
    }
    pub fn centre(&self) -> usize {
        1
    }
}

impl Model for TwoSheet {
    fn name(&self) -> &'static str {
        "two-sheet"
    }
    fn components(&self) -> &[&'static str] {
        &self.names
    }
    fn blocks(&self) -> Vec<Block> {
        self.block_comps()
            .into_iter()
            .map(|components| Block { components })
            .collect()
    }
    fn kt(&self) -> f64 {
        self.kt
    }
    fn energy(&self, b: usize, qx: f64, qy: f64) -> Mat {
        Self::sub(&self.basis_energy(qx.hypot(qy)), &self.block_comps()[b])
    }
    fn mobility(&self, b: usize, qx: f64, qy: f64, kin: &Kinetics) -> Mat {
        Self::sub(
            &self.basis_mobility(qx.hypot(qy), kin),
            &self.block_comps()[b],
        )
    }
    /// <|t|^2>/A = <|c|^2>/A = (kT/4)(1/E1 + 1/E2); <|us|^2>/A = (kT/4)(1/B1 + 1/B2)/q^2.
    fn spectrum_theory(&self, c: usize, q: f64) -> f64 {
        let [a, b] = self.spec.sheets;
        match self.names[c] {
            "t" | "c" => 0.25 * self.kt * (1.0 / bend(&a, q) + 1.0 / bend(&b, q)),
            _ => {
                let q2 = q * q;
                let inv = |s: &SheetSpec| 1.0 / (s.longitudinal_modulus().unwrap_or(f64::NAN) * q2);
                0.25 * self.kt * (inv(&a) + inv(&b))
            }
        }
    }
    fn spectra(&self) -> Vec<Channel> {
        self.names
            .iter()
            .enumerate()
            .map(|(i, n)| Channel::single(n, i))
            .collect()
    }
    fn correlations(&self) -> Vec<Channel> {
        self.spectra()
    }
    fn rates_theory(&self, b: usize, q: f64, kin: &Kinetics) -> Vec<f64> {
        if self.identical {
            return self.mode_rates(q, b == 1, kin);
        }
        // Sheets that differ: no closed form; the eigenvalues of Lambda E of the
        // coupled block.
        let e = self.energy(b, q, 0.0);
        let l = self.mobility(b, q, 0.0, kin);
        let mut r: Vec<f64> = l.mul(&e).eigenvalues().iter().map(|z| z.re).collect();
        r.sort_by(f64::total_cmp);
        r
    }
    /// Identical sheets: e^{-Gamma t} S (1x1), or Sylvester's formula for the 2x2
    /// sector, C(t) = [e^{-l1 t}(kT Lambda - l2 S) - e^{-l2 t}(kT Lambda - l1 S)]/(l1 - l2),
    /// from the closed-form sector mobilities. Sheets that differ: e^{-Lambda E t} kT E^-1.
    fn correlation_theory(&self, a: usize, b: usize, q: f64, t: f64, kin: &Kinetics) -> f64 {
        let (ba, ia) = self.locate(a);
        let (bb, ib) = self.locate(b);
        if ba != bb {
            return 0.0;
        }
        if self.identical {
            let odd = ba == 1;
            let r = self.mode_rates(q, odd, kin);
            if self.layout == Layout::Heights {
                return self.spectrum_theory(a, q) * (-r[0] * t).exp();
            }
            let (e, m) = self.sector_2x2(q, odd, kin);
            let s = [1.0 / e[0], 1.0 / e[1]].map(|x| self.kt * x);
            let sij = if ia == ib { s[ia] } else { 0.0 };
            let ktl = self.kt * m[ia][ib];
            let (l1, l2) = (r[0], r[1]);
            if (l2 - l1) <= 1e-9 * l2 {
                return sij * (-l1 * t).exp();
            }
            return ((-l1 * t).exp() * (ktl - l2 * sij) - (-l2 * t).exp() * (ktl - l1 * sij))
                / (l1 - l2);
        }
        let e = self.energy(ba, q, 0.0);
        let l = self.mobility(ba, q, 0.0, kin);
        let s = e.spd_inverse().expect("positive definite").scale(self.kt);
        let dim = e.dim;
        let d = ou_propagators(&l.mul(&e), &Mat::zeros(dim), t).0;
        d.mul(&s).a[ia][ib]
    }
    fn describe(&self) -> Vec<String> {
        let sheet = |s: &SheetSpec| {
            let kind = match s.kind {
                SheetKind::Fluid { stretching: None } => {
                    "fluid, laterally incompressible".to_string()
                }
                SheetKind::Fluid {
                    stretching: Some(k),
                } => format!("fluid, area compressibility K_a = {k:.4e}"),
                SheetKind::Tethered {
                    lame_mu,
                    lame_lambda,
                } => format!("tethered (harmonic), mu = {lame_mu:.4e}, lambda = {lame_lambda:.4e}"),
            };
            format!(
                "kappa = {:.4e}, sigma = {:.4e}, {kind}, {}",
                s.kappa,
                s.tension,
                match s.friction {
                    Some(z) => format!("bare mobility L0 = {:.4e}", 1.0 / z),
                    None => "impermeable".into(),
                }
            )
        };
        let [a, b] = self.spec.sheets;
        let mut v = vec![
            format!(
                "two sheets a distance d = {:.4e} apart, kT = {:.4e}",
                self.spec.separation, self.kt
            ),
            format!("  sheet 1 (z = +d/2): {}", sheet(&a)),
            format!("  sheet 2 (z = -d/2): {}", sheet(&b)),
        ];
        v.push(match (self.identical, self.layout) {
            (true, Layout::Heights) => "identical incompressible sheets: thickness t = (h1-h2)/2 and centre c = (h1+h2)/2 evolve as independent 1x1 modes with the laterally rigid Stokes mobilities".into(),
            (true, Layout::WithInPlane) => "identical sheets with in-plane elasticity: (t, us) and (c, ud) are the two mirror sectors, 2x2 blocks each (us, ud: mean and difference of the longitudinal phonons)".into(),
            (false, Layout::Heights) => "sheets differ: (t, c) is one coupled 2x2 block".into(),
            (false, Layout::WithInPlane) => "sheets differ: (t, c, us, ud) is one coupled 4x4 block".into(),
        });
        v.push(
            "transverse in-plane modes decouple at linear order and are not observed: not modelled"
                .into(),
        );
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    #[test]
    fn far_apart_sheets_are_independent_zimm_sheets() {
        let (eta, q) = (1.3, 2.0);
        let m = sheet_mobility(q, 50.0, eta, [0.0, 0.0]);
        let z0 = 1.0 / (4.0 * eta * q);
        for i in 0..4 {
            assert!(rel(m.a[i][i], z0) < 1e-14);
            for j in 0..4 {
                if i != j {
                    assert!(m.a[i][j].abs() < 1e-40 * z0, "{i}{j}: {}", m.a[i][j]);
                }
            }
        }
        let s = sectors(q, 50.0, eta, 0.0);
        // Per sheet 1/(4 eta q): thickness and centre both get z0/2 (their energy is 2E).
        for x in [s.tt, s.cc, s.uu, s.dd, s.t_rigid, s.c_rigid] {
            assert!(rel(x, 0.5 * z0) < 1e-14, "{x}");
        }
    }

    #[test]
    fn close_sheets_squeeze_flow_and_centre_doubling() {
        let eta = 0.7;
        for (q, d) in [(1.0, 1e-3), (3.0, 1e-4), (0.01, 0.1)] {
            let s = sectors(q, d, eta, 0.0);
            let lub = squeeze_flow_mobility(q, d, eta);
            // Next order is relative (qd) (docs: x^3/12 (1 - x/2 + ...)).
            assert!(rel(s.t_rigid, lub) < 2.0 * q * d, "{} vs {lub}", s.t_rigid);
            // Laterally free sheets: plug flow, M_tt ~ z0 x^2/4 = q d^2/(16 eta).
            assert!(rel(s.tt, q * d * d / (16.0 * eta)) < 2.0 * q * d);
            // The centre moves as one sheet carrying both forces: 2 x (z0/2).
            let z0 = 1.0 / (4.0 * eta * q);
            assert!(rel(s.c_rigid, z0) < 2.0 * q * d);
        }
    }

    /// The closed sector forms against the assembled sheet-basis matrix, at every kd.
    #[test]
    fn sectors_match_the_assembled_matrix() {
        let (eta, l0) = (2.0, 0.3);
        for &x in &[1e-3, 0.05, 0.4, 0.6, 1.0, 3.0, 20.0] {
            let (q, d) = (1.7, x / 1.7);
            let s = sectors(q, d, eta, l0);
            let m = sheet_mobility(q, d, eta, [l0, l0]);
            let pinv = Mat::from_rows(&[
                &[0.5, -0.5, 0.0, 0.0],
                &[0.5, 0.5, 0.0, 0.0],
                &[0.0, 0.0, 0.5, 0.5],
                &[0.0, 0.0, 0.5, -0.5],
            ]);
            let mx = pinv.mul(&m).mul(&pinv.transpose());
            let tol = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (a.abs() + b.abs()).max(1e-300);
            assert!(tol(mx.a[0][0], s.tt), "x = {x}: {} {}", mx.a[0][0], s.tt);
            assert!(tol(mx.a[0][2], s.tu));
            assert!(tol(mx.a[2][2], s.uu));
            assert!(tol(mx.a[1][1], s.cc));
            assert!(tol(mx.a[1][3], s.cd));
            assert!(tol(mx.a[3][3], s.dd));
            for (i, j) in [(0, 1), (0, 3), (1, 2), (2, 3)] {
                assert!(mx.a[i][j].abs() < 1e-15 * s.uu, "sector coupling {i}{j}");
            }
            let schur_t = mx.a[0][0] - mx.a[0][2] * mx.a[0][2] / mx.a[2][2];
            let schur_c = mx.a[1][1] - mx.a[1][3] * mx.a[1][3] / mx.a[3][3];
            // The assembled Schur complement cancels at small x; the closed form does not.
            let t = if x < 0.01 { 1e-4 } else { 1e-10 };
            assert!(
                rel(schur_t, s.t_rigid) < t,
                "x = {x}: {schur_t} {}",
                s.t_rigid
            );
            assert!(rel(schur_c, s.c_rigid) < 1e-10);
        }
    }

    /// Dissipation is positive: the 4x4 Stokes mobility is positive definite at every kd.
    #[test]
    fn mobility_is_positive_definite() {
        for &x in &[1e-2, 0.1, 1.0, 10.0] {
            let m = sheet_mobility(1.0, x, 1.0, [0.0, 0.0]);
            assert!(m.cholesky().is_some(), "x = {x}");
            assert!(m.is_symmetric());
        }
    }
}
