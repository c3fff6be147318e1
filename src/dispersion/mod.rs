//! `flicker dispersion`: the complex dispersion relation omega(q) of a planar
//! membrane between two identical fluids of density rho and viscosity eta (seed
//! 000, PHYSICS.md §10), for the elastic-surface, director (slaved), frictional
//! director and inertial director models. Derivation: docs/dispersion.md.
//!
//! Convention: every field ~ exp(i q x - i omega t), omega = f0 - i Gamma, so a
//! mode oscillates at angular frequency f0 >= 0 and decays at rate Gamma > 0.
//! With m = sqrt(q^2 - i omega rho/eta), Re m > 0 (the flow decays away from the
//! membrane), linearised Navier–Stokes on both sides, no slip, the in-plane
//! incompressible membrane and the normal-stress balance give
//!
//!   2 rho m omega^2 = gamma*(q, omega) q^3 (m - q).
//!
//! In units of the viscous rate omega_v = eta q^2/rho, omega = omega_v w, m = q s:
//! s (2 w^2 - mu) + mu = 0 with s^2 = 1 - i w and mu = rho gamma*/(eta^2 q) (the
//! seed's mu_c with nu = eta). Eliminating s and the trivial root w = 0 leaves the
//! polynomial 4 w D (w^2 D - c N) - i (2 w^2 D - c N)^2 = 0 for gamma* = N/D
//! (N, D polynomials in w), c = rho/(eta^2 q); a root is physical when
//! s = mu/(mu - 2 w^2) has Re s > 0.

pub mod output;
pub use output::{DispersionArgs, command};
pub mod poly;

use crate::scene::{DirectorDynamics, DispersionScene};
use num_complex::Complex64 as C;
use poly::Poly;

/// A membrane model with its effective tension gamma*(q, omega).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Model {
    /// Helfrich: gamma* = sigma + kappa q^2.
    ElasticSurface,
    /// Slaved director: gamma* = sigma + k2 kappa q^2/(k2 + kappa q^2).
    Director,
    /// eta1 do/dt = -dH/do: gamma* = sigma + k2 K/(k2 + K), K = kappa q^2 - i omega eta1.
    FrictionalDirector,
    /// eta0 d2o/dt2 = -eta1 do/dt - dH/do: K = kappa q^2 - i omega eta1 - eta0 omega^2.
    InertialDirector,
}

impl Model {
    pub fn name(self) -> &'static str {
        match self {
            Model::ElasticSurface => "elastic-surface",
            Model::Director => "director",
            Model::FrictionalDirector => "frictional-director",
            Model::InertialDirector => "inertial-director",
        }
    }
    /// Whether gamma* depends on omega (a director with dynamics).
    pub fn is_dynamic(self) -> bool {
        matches!(self, Model::FrictionalDirector | Model::InertialDirector)
    }
}

/// The physical parameters: membrane and fluid (each side).
#[derive(Clone, Debug, PartialEq)]
pub struct Params {
    pub kappa: f64,
    pub tension: f64,
    /// Tilt modulus k2 (director models).
    pub k2: Option<f64>,
    /// Director friction eta1.
    pub eta1: Option<f64>,
    /// Director inertia eta0.
    pub eta0: Option<f64>,
    pub density: f64,
    pub viscosity: f64,
}

impl Params {
    pub fn from_scene(s: &DispersionScene) -> Self {
        let d = s.membrane.director.as_ref();
        let (eta1, eta0) = match d.map(|d| d.dynamics) {
            Some(DirectorDynamics::Frictional { friction }) => (Some(friction), None),
            Some(DirectorDynamics::Inertial { friction, inertia }) => {
                (Some(friction), Some(inertia))
            }
            _ => (None, None),
        };
        Params {
            kappa: s.membrane.kappa,
            tension: s.membrane.tension,
            k2: d.map(|d| d.tilt_modulus),
            eta1,
            eta0,
            density: s.density,
            viscosity: s.viscosity,
        }
    }

    /// The models the parameters define: always the elastic surface (the k2 -> oo
    /// reference), the slaved director with a tilt modulus, the frictional director
    /// with a director friction, the inertial director with a director inertia.
    pub fn models(&self) -> Vec<Model> {
        let mut m = vec![Model::ElasticSurface];
        if self.k2.is_some() {
            m.push(Model::Director);
        }
        if self.k2.is_some() && self.eta1.is_some() {
            m.push(Model::FrictionalDirector);
        }
        if self.k2.is_some() && self.eta1.is_some() && self.eta0.is_some() {
            m.push(Model::InertialDirector);
        }
        m
    }

    /// q0 = sqrt(k2/kappa), where the director models part from the elastic surface.
    pub fn q0(&self) -> Option<f64> {
        self.k2.map(|k2| (k2 / self.kappa).sqrt())
    }

    /// Viscous rate omega_v = eta q^2/rho: the unit of omega at wave number q.
    pub fn viscous_rate(&self, q: f64) -> f64 {
        self.viscosity * q * q / self.density
    }

    /// The director's stiffness K(omega) = kappa q^2 - i omega eta1 - eta0 omega^2
    /// as a polynomial in w = omega/omega_v (only the terms the model has).
    fn k_poly(&self, m: Model, q: f64) -> Poly {
        let wv = self.viscous_rate(q);
        let mut k = vec![C::new(self.kappa * q * q, 0.0)];
        if m.is_dynamic() {
            k.push(C::new(0.0, -self.eta1.unwrap_or(0.0) * wv));
        }
        if m == Model::InertialDirector {
            k.push(C::new(-self.eta0.unwrap_or(0.0) * wv * wv, 0.0));
        }
        Poly(k)
    }

    /// gamma* = N(w)/D(w) as polynomials in w = omega/omega_v.
    fn tension_poly(&self, m: Model, q: f64) -> (Poly, Poly) {
        match (m, self.k2) {
            (Model::ElasticSurface, _) | (_, None) => (
                Poly::real(&[self.tension + self.kappa * q * q]),
                Poly::real(&[1.0]),
            ),
            (Model::Director, Some(k2)) => {
                // The slaved director's closed form, from the director model.
                let g = crate::model::director::effective_tension(self.kappa, self.tension, k2, q);
                (Poly::real(&[g]), Poly::real(&[1.0]))
            }
            (_, Some(k2)) => {
                let k = self.k_poly(m, q);
                let d = k.add(&Poly::real(&[k2]));
                // N = sigma (k2 + K) + k2 K; divide both by k2 to keep numbers O(1).
                let n = d
                    .scale(C::new(self.tension, 0.0))
                    .add(&k.scale(C::new(k2, 0.0)));
                (
                    n.scale(C::new(1.0 / k2, 0.0)),
                    d.scale(C::new(1.0 / k2, 0.0)),
                )
            }
        }
    }

    /// gamma*(q, omega) for complex omega.
    pub fn effective_tension(&self, m: Model, q: f64, omega: C) -> C {
        let (n, d) = self.tension_poly(m, q);
        let w = omega / self.viscous_rate(q);
        n.eval(w) / d.eval(w)
    }

    /// The dispersion polynomial in w (trivial root w = 0 removed), with N, D and c.
    fn dispersion_poly(&self, m: Model, q: f64) -> (Poly, Poly, Poly, f64) {
        let (n, d) = self.tension_poly(m, q);
        let c = self.density / (self.viscosity * self.viscosity * q);
        let x = d.shift(2); // w^2 D
        let y = n.scale(C::new(c, 0.0)); // c N
        let a = d
            .shift(1)
            .mul(&x.add(&y.scale(C::new(-1.0, 0.0))))
            .scale(C::new(4.0, 0.0));
        let b = x.scale(C::new(2.0, 0.0)).add(&y.scale(C::new(-1.0, 0.0)));
        let p = a.add(&b.mul(&b).scale(C::new(0.0, -1.0)));
        (p, n, d, c)
    }

    /// Residual of the unsquared relation 2 rho m omega^2 - gamma* q^3 (m - q), with
    /// the principal m (Re m >= 0), relative to its terms: for checking roots.
    /// m - q = -i omega rho/(eta (m + q)) avoids the cancellation at |omega| << omega_v.
    pub fn residual(&self, m: Model, q: f64, omega: C) -> f64 {
        let k = C::new(0.0, -1.0) * omega * self.density / self.viscosity;
        let mm = (C::new(q * q, 0.0) + k).sqrt();
        let g = self.effective_tension(m, q, omega);
        let lhs = 2.0 * self.density * mm * omega * omega;
        let rhs = g * q.powi(3) * (k / (mm + q));
        (lhs - rhs).norm() / (lhs.norm() + rhs.norm()).max(f64::MIN_POSITIVE)
    }

    /// All physical roots at q, least damped first. Each complex pair (omega,
    /// -conj(omega)) is listed once, with Re omega > 0; overdamped roots have f0 = 0.
    ///
    /// The squared polynomial's roots are candidates; each is polished by Newton
    /// steps on the unsquared relation divided by w,
    /// g(w) = 2 s w D + i c N/(1 + s) = 0 (from s (2 w^2 D - c N) + c N = 0 with
    /// s - 1 = -i w/(1 + s)), on the decaying branch s = sqrt(1 - i w), Re s >= 0.
    /// It is well conditioned where the polynomial is not: |w| >> 1 (the inviscid
    /// limit) and |w| << 1 (the Stokes limit, where s - 1 would cancel). A candidate
    /// is kept if g vanishes there: the squaring's spurious roots solve the relation
    /// with -s instead.
    pub fn roots(&self, m: Model, q: f64) -> Vec<Root> {
        let (p, n, d, c) = self.dispersion_poly(m, q);
        let wv = self.viscous_rate(q);
        let Some(mut ws) = p.roots() else {
            return vec![];
        };
        // At large c (tiny viscosity) the polynomial's coefficients span so many
        // decades that its roots lose their digits; the inviscid relation
        // w^2 D = (c/2) N (m >> q) is low-degree and well scaled there, and its
        // roots are starting points that the polish below carries onto the full one.
        let inviscid = d.shift(2).add(&n.scale(C::new(-0.5 * c, 0.0)));
        ws.extend(inviscid.roots().unwrap_or_default());
        let one = C::new(1.0, 0.0);
        let i = C::new(0.0, 1.0);
        let (dn, dd) = (poly::derivative(&n), poly::derivative(&d));
        // g, a scale of its terms (for a relative test), s, and g'.
        let g = |w: C| {
            let s = (one - i * w).sqrt();
            let (nv, dv) = (n.eval(w), d.eval(w));
            let t1 = 2.0 * s * w * dv;
            let t2 = i * c * nv / (one + s);
            let ds = -i / (2.0 * s);
            let dg = 2.0 * (ds * w + s) * dv
                + 2.0 * s * w * dd.eval(w)
                + i * c * (dn.eval(w) / (one + s) - nv * ds / ((one + s) * (one + s)));
            (t1 + t2, t1.norm() + t2.norm(), s, dg)
        };
        let mut out: Vec<Root> = Vec::new();
        for mut w in ws {
            if w == C::default() || d.eval(w) == C::default() {
                continue;
            }
            let (mut gv, _, _, mut dg) = g(w);
            for _ in 0..30 {
                let cand = w - gv / dg;
                if !cand.is_finite() {
                    break;
                }
                let (gc, _, _, dc) = g(cand);
                if gc.norm() < gv.norm() {
                    (w, gv, dg) = (cand, gc, dc);
                } else {
                    break;
                }
            }
            let (gv, scale, mut s, dg) = g(w);
            let off = gv.norm();
            if w.re < 0.0 {
                // Roots come in pairs (w, -conj w) with s -> conj s: report the one
                // with f0 >= 0, whichever the polish landed on.
                (w, s) = (-w.conj(), s.conj());
            }
            if !m.is_dynamic() && w.norm() > 1e3 {
                // Nearly inviscid: the polish leaves Im w at the rounding of |w|, but
                // Gamma/f0 ~ |w|^(-1/2)/3 can be far smaller. The exact relation in
                // the form w = w0 sqrt(1 - 1/s(w)), w0^2 = c gamma*/2, keeps the
                // relative digits of Im w and contracts by about |w|^(-1/2)/4.
                let w0 = (0.5 * c * (n.eval(C::default()) / d.eval(C::default())).re).sqrt();
                for _ in 0..20 {
                    let next = w0 * (one - s.inv()).sqrt();
                    if next == w || !next.is_finite() {
                        break;
                    }
                    w = next;
                    s = (one - i * w).sqrt();
                }
            }
            // Rounding in g (about eps times its terms) moves a simple root by about
            // dw; capped where a near-double root makes the linear estimate blow up.
            let dw = (64.0 * f64::EPSILON * scale / dg.norm()).min(REAL_TOL * w.norm());
            // Re s to within its own uncertainty dw |ds/dw| = dw/(2|s|) of zero is
            // on the cut: the flow would not decay.
            if off.is_nan() || off > 1e-9 * scale || !(s.re > 8.0 * dw / (2.0 * s.norm())) {
                continue; // spurious (squaring) or on the cut
            }
            let omega = w * wv;
            // A small real part the precision resolves, on a root damped faster than
            // the viscous rate, is an oscillation (a director's friction at tiny
            // viscosity: f0 ~ sqrt(eta)), not a double root's rounding.
            let resolved = -w.im >= 1.0 && w.re.abs() > 8.0 * dw;
            let root = if omega.re.abs() <= REAL_TOL * omega.norm() && !resolved {
                if -w.im >= 1.0 {
                    // Overdamped faster than the viscous rate: m would be imaginary
                    // (no decaying flow); within tolerance of the cut, not a mode.
                    continue;
                }
                Root {
                    omega: C::new(0.0, omega.im),
                    s,
                }
            } else {
                Root { omega, s }
            };
            // A candidate the polish moved onto a root already found.
            if out
                .iter()
                .any(|r| (r.omega - root.omega).norm() <= 1e-12 * root.omega.norm())
            {
                continue;
            }
            out.push(root);
        }
        out.sort_by(|a, b| a.damping().total_cmp(&b.damping()));
        out
    }

    /// The membrane mode: the least-damped physical root.
    pub fn membrane_root(&self, m: Model, q: f64) -> Option<Root> {
        self.roots(m, q).into_iter().next()
    }

    /// Whether the membrane mode oscillates at q (None: no physical root).
    pub fn oscillatory(&self, m: Model, q: f64) -> Option<bool> {
        self.membrane_root(m, q).map(|r| r.frequency() > 0.0)
    }

    /// Every overdamped–oscillatory transition of the membrane mode between
    /// consecutive grid points, refined by bisection in ln q on the root finder's
    /// own verdict (not read off the grid).
    pub fn transitions(&self, m: Model, grid: &[f64]) -> Vec<f64> {
        let osc: Vec<Option<bool>> = grid.iter().map(|&q| self.oscillatory(m, q)).collect();
        let mut out = Vec::new();
        for i in 1..grid.len() {
            let (Some(a), Some(b)) = (osc[i - 1], osc[i]) else {
                continue;
            };
            if a == b {
                continue;
            }
            let (mut lo, mut hi) = (grid[i - 1].ln(), grid[i].ln());
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if mid <= lo || mid >= hi {
                    break;
                }
                match self.oscillatory(m, mid.exp()) {
                    Some(v) if v == a => lo = mid,
                    Some(_) => hi = mid,
                    None => break,
                }
            }
            out.push((0.5 * (lo + hi)).exp());
        }
        out
    }

    /// y = rho gamma*/(4 eta^2 q) with eta the viscosity of each fluid, gamma* at
    /// the membrane root (its real part for a director with dynamics).
    pub fn y(&self, m: Model, q: f64, omega: C) -> f64 {
        self.density * self.effective_tension(m, q, omega).re
            / (4.0 * self.viscosity * self.viscosity * q)
    }

    /// The transverse viscosity gamma' implied by a director with dynamics, defined
    /// by gamma*(omega) = gamma*_slaved - i omega gamma' (complex in general: for the
    /// frictional director eta1 k2^2/((k2 + kappa q^2)(k2 + kappa q^2 - i omega eta1))).
    pub fn transverse_viscosity(&self, m: Model, q: f64, omega: C) -> Option<C> {
        if !m.is_dynamic() || omega == C::default() {
            return None;
        }
        let slaved = self.effective_tension(Model::Director, q, omega);
        let g = self.effective_tension(m, q, omega);
        Some((slaved - g) / (C::new(0.0, 1.0) * omega))
    }

    /// Its low-frequency limit eta1 k2^2/(k2 + kappa q^2)^2.
    pub fn transverse_viscosity_static(&self, q: f64) -> Option<f64> {
        let (k2, eta1) = (self.k2?, self.eta1?);
        let a = k2 + self.kappa * q * q;
        Some(eta1 * k2 * k2 / (a * a))
    }
}

/// |Re omega| below this fraction of |omega| counts as overdamped (a double root
/// is only resolved to about sqrt(machine epsilon)).
pub const REAL_TOL: f64 = 1e-7;

/// A physical root omega = f0 - i Gamma with s = m/q.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Root {
    pub omega: C,
    pub s: C,
}

impl Root {
    /// f0 = Re omega >= 0 (angular frequency).
    pub fn frequency(&self) -> f64 {
        self.omega.re
    }
    /// Gamma = -Im omega (decay rate).
    pub fn damping(&self) -> f64 {
        -self.omega.im
    }
}

/// The critical mu = rho gamma*/(eta^2 q) of the overdamped–oscillatory transition
/// for a frequency-independent gamma*: the overdamped roots w = -i x satisfy
/// mu = 2 s (1 - s)(1 + s)^2 with s = sqrt(1 - x) in (0, 1), whose maximum, at
/// s = (1 + sqrt 17)/8, is where the two real roots merge.
pub fn critical_mu() -> f64 {
    let s = (1.0 + 17f64.sqrt()) / 8.0;
    2.0 * s * (1.0 - s) * (1.0 + s) * (1.0 + s)
}

/// The same in y = rho gamma*/(4 eta^2 q) = mu/4 (about 0.3098).
pub fn critical_y() -> f64 {
    critical_mu() / 4.0
}

/// Physical roots w = omega/omega_v of the nondimensional relation at mu, least
/// damped first (frequency-independent gamma*: the seed's figure).
pub fn nondimensional_roots(mu: f64) -> Vec<C> {
    let p = Params {
        kappa: 0.0,
        tension: mu,
        k2: None,
        eta1: None,
        eta0: None,
        density: 1.0,
        viscosity: 1.0,
    };
    // With rho = eta = q = 1: omega_v = 1, c = 1, gamma* = mu.
    p.roots(Model::ElasticSurface, 1.0)
        .into_iter()
        .map(|r| r.omega)
        .collect()
}

/// Log-spaced grid of `n` points from a to b.
pub fn log_grid(a: f64, b: f64, n: usize) -> Vec<f64> {
    let (la, lb) = (a.ln(), b.ln());
    (0..n)
        .map(|i| {
            if i + 1 == n {
                b
            } else {
                (la + (lb - la) * i as f64 / (n - 1).max(1) as f64).exp()
            }
        })
        .collect()
}

/// One model's curves over the q grid.
#[derive(Clone, Debug)]
pub struct Curve {
    pub model: Model,
    pub frequency: Vec<f64>,
    pub damping: Vec<f64>,
    /// Physical roots per q, least damped first.
    pub roots: Vec<Vec<Root>>,
    /// Re and Im of gamma* at the membrane root.
    pub tension: Vec<C>,
    pub y: Vec<f64>,
    /// Refined transitions in the q range.
    pub transitions: Vec<f64>,
    /// Transverse viscosity at the membrane root (directors with dynamics).
    pub transverse: Vec<Option<C>>,
}

/// Everything `flicker dispersion` computes.
#[derive(Clone, Debug)]
pub struct Dispersion {
    pub params: Params,
    pub q: Vec<f64>,
    pub curves: Vec<Curve>,
    /// Seed 000's nondimensional figure: y, and f1, Gamma1 of the two least-damped roots.
    pub y_nd: Vec<f64>,
    pub f1: [Vec<f64>; 2],
    pub g1: [Vec<f64>; 2],
}

pub fn compute(params: &Params, q_min: f64, q_max: f64, points: usize) -> Dispersion {
    let q = log_grid(q_min, q_max, points);
    let curves = params
        .models()
        .into_iter()
        .map(|m| {
            let roots: Vec<Vec<Root>> = q.iter().map(|&qq| params.roots(m, qq)).collect();
            let mem = |i: usize| roots[i].first().map(|r| r.omega);
            let frequency = (0..q.len())
                .map(|i| mem(i).map_or(f64::NAN, |w| w.re))
                .collect();
            let damping = (0..q.len())
                .map(|i| mem(i).map_or(f64::NAN, |w| -w.im))
                .collect();
            let tension = (0..q.len())
                .map(|i| {
                    mem(i).map_or(C::new(f64::NAN, f64::NAN), |w| {
                        params.effective_tension(m, q[i], w)
                    })
                })
                .collect();
            let y = (0..q.len())
                .map(|i| mem(i).map_or(f64::NAN, |w| params.y(m, q[i], w)))
                .collect();
            let transverse = (0..q.len())
                .map(|i| mem(i).and_then(|w| params.transverse_viscosity(m, q[i], w)))
                .collect();
            Curve {
                model: m,
                frequency,
                damping,
                transitions: params.transitions(m, &q),
                roots,
                tension,
                y,
                transverse,
            }
        })
        .collect();
    let y_nd = log_grid(1e-2, 1e2, 401);
    let mut f1 = [vec![f64::NAN; y_nd.len()], vec![f64::NAN; y_nd.len()]];
    let mut g1 = f1.clone();
    for (i, &y) in y_nd.iter().enumerate() {
        for (b, w) in nondimensional_roots(4.0 * y)
            .into_iter()
            .take(2)
            .enumerate()
        {
            f1[b][i] = w.re;
            g1[b][i] = -w.im;
        }
    }
    Dispersion {
        params: params.clone(),
        q,
        curves,
        y_nd,
        f1,
        g1,
    }
}
