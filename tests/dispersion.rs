//! `flicker dispersion` (src/dispersion/): the complex dispersion relation of a
//! planar membrane between two fluids against its limits and against closed forms
//! computed here, independently of the solver.
use crate::common::BIN;

use flicker::dispersion::{Model, Params, critical_mu, log_grid};
use num_complex::Complex64 as C;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The bilayer of configs/bilayer-water.toml (nm, us, kT).
fn bilayer() -> Params {
    Params {
        kappa: 20.0,
        tension: 0.243,
        k2: Some(10.0),
        eta1: Some(0.01),
        eta0: None,
        density: 2.43e-10,
        viscosity: 2.17e-4,
    }
}

/// gamma* of the frequency-independent models, written out here.
fn gamma_static(p: &Params, m: Model, q: f64) -> f64 {
    let kq2 = p.kappa * q * q;
    match m {
        Model::ElasticSurface => p.tension + kq2,
        Model::Director => {
            let k2 = p.k2.unwrap();
            p.tension + k2 * kq2 / (k2 + kq2)
        }
        _ => unreachable!(),
    }
}

fn membrane(p: &Params, m: Model, q: f64) -> C {
    p.membrane_root(m, q)
        .unwrap_or_else(|| panic!("{}: no physical root at q = {q:e}", m.name()))
        .omega
}

/// Stokes limit (rho -> 0): Gamma = gamma* q/(4 eta), overdamped; the relative
/// error is O(y), y = rho gamma*/(4 eta^2 q), so it falls with rho.
/// (It caught a polish on s A + B, where s - 1 cancels at |w| << 1: errors of
/// 3e-6 at y = 9e-11.)
#[test]
fn stokes_limit() {
    for m in [Model::ElasticSurface, Model::Director] {
        for q in [1e-3, 1e-2, 0.3, 1.0, 5.0] {
            let mut errs = Vec::new();
            for rho in [2.43e-16, 2.43e-18] {
                let p = Params {
                    density: rho,
                    ..bilayer()
                };
                let w = membrane(&p, m, q);
                let g = gamma_static(&p, m, q);
                let y = rho * g / (4.0 * p.viscosity.powi(2) * q);
                let stokes = g * q / (4.0 * p.viscosity);
                let err = (-w.im / stokes - 1.0).abs();
                assert_eq!(w.re, 0.0, "{} q = {q}: not overdamped", m.name());
                assert!(
                    err < 3.0 * y + 1e-12,
                    "{} q = {q}: err {err:e}, y {y:e}",
                    m.name()
                );
                errs.push(err);
            }
            // 100x less density, about 100x closer (down to rounding).
            assert!(errs[1] < errs[0] / 30.0 || errs[1] < 1e-12, "{errs:?}");
        }
    }
    // The frictional director in the Stokes limit: Gamma = gamma*(q, -i Gamma) q/(4 eta),
    // gamma* taken at the root itself (a self-consistent, not a closed, form).
    let p = Params {
        density: 2.43e-18,
        ..bilayer()
    };
    for q in [1e-3, 1e-2, 0.1, 1.0] {
        let w = membrane(&p, Model::FrictionalDirector, q);
        let gamma = -w.im;
        let k2 = p.k2.unwrap();
        let kk = p.kappa * q * q - gamma * p.eta1.unwrap(); // K(omega = -i Gamma)
        let g = p.tension + k2 * kk / (k2 + kk);
        let stokes = g * q / (4.0 * p.viscosity);
        assert!(
            (gamma / stokes - 1.0).abs() < 1e-6,
            "q = {q}: {gamma:e} vs {stokes:e}"
        );
    }
}

/// Inviscid limit (eta -> 0): omega^2 = gamma* q^3/(2 rho); the correction is
/// O(mu^(-1/4)) with mu = rho gamma*/(eta^2 q) (the viscous boundary layer).
#[test]
fn inviscid_limit() {
    for m in [Model::ElasticSurface, Model::Director] {
        for q in [1e-3, 0.1, 1.0, 5.0] {
            let mut errs = Vec::new();
            for eta in [1e-12, 1e-16] {
                let p = Params {
                    viscosity: eta,
                    ..bilayer()
                };
                let g = gamma_static(&p, m, q);
                let mu = p.density * g / (eta * eta * q);
                let w = membrane(&p, m, q);
                let w2 = g * q.powi(3) / (2.0 * p.density);
                let err = ((w * w).norm() / w2 - 1.0).abs();
                assert!(
                    w.re > 0.0 && -w.im < 0.1 * w.re,
                    "{} q = {q}: {w}",
                    m.name()
                );
                assert!(
                    err < 3.0 * mu.powf(-0.25),
                    "{} q = {q}: err {err:e}",
                    m.name()
                );
                errs.push(err);
            }
            // eta 1e4 smaller: mu 1e8 larger, error about 100x smaller.
            assert!(errs[1] < errs[0] / 30.0, "{} q = {q}: {errs:?}", m.name());
        }
    }
}

/// Near the smallest viscosity a scene may have (mu up to 1e36 at a range end):
/// the elastic surface's damping is the boundary layer's,
/// Gamma/f0 = (mu/2)^(-1/4)/(2 sqrt 2) to O(mu^(-1/4)) (from
/// omega^2 = gamma* q^3 (1 - q/m)/(2 rho) with m = q sqrt(-i w)), at every q; and
/// the frictional director keeps a membrane root at every q, its director-friction
/// mode overdamped-like with f0 ~ sqrt(eta). (At eta = 1e-40 the damping came out
/// negative; at 1e-16 five wave numbers had no root: their f0 < 0 mirror was the
/// one the polish reached, or Re s was below a fixed tolerance.)
#[test]
fn damping_resolved_near_the_inviscid_limit() {
    let (q_min, q_max) = (1e-5, 10.0);
    for eta in [1e-16, 2.5e-21] {
        let p = Params {
            viscosity: eta,
            ..bilayer()
        };
        for q in log_grid(q_min, q_max, 61) {
            let g = gamma_static(&p, Model::ElasticSurface, q);
            let mu = p.density * g / (eta * eta * q);
            assert!(mu <= flicker::scene::MAX_DISPERSION_MU);
            let w = membrane(&p, Model::ElasticSurface, q);
            let expect = (mu / 2.0).powf(-0.25) / (2.0 * 2f64.sqrt());
            let err = (-w.im / w.re / expect - 1.0).abs();
            assert!(
                err < 3.0 * mu.powf(-0.25),
                "eta {eta:e} q = {q:e}: Gamma/f0 {:e} vs {expect:e}",
                -w.im / w.re
            );
            let r = membrane(&p, Model::FrictionalDirector, q);
            assert!(r.re >= 0.0 && -r.im > 0.0, "eta {eta:e} q = {q:e}: {r}");
        }
    }
    // f0 of the overdamped-like director mode at q = 0.02 scales as sqrt(eta).
    let f = |eta: f64| {
        membrane(
            &Params {
                viscosity: eta,
                ..bilayer()
            },
            Model::FrictionalDirector,
            0.02,
        )
    };
    let (a, b) = (f(1e-16), f(1e-20));
    assert!((a.im / b.im - 1.0).abs() < 1e-6, "{a} {b}");
    assert!((a.re / b.re / 100.0 - 1.0).abs() < 1e-3, "{a} {b}");
}

/// Largest relative step |omega_{i+1} - omega_i|/|omega_i| of the membrane
/// mode along a log grid.
fn max_jump(p: &Params, m: Model, a: f64, b: f64, n: usize) -> f64 {
    let w: Vec<C> = log_grid(a, b, n)
        .iter()
        .map(|&q| membrane(p, m, q))
        .collect();
    w.windows(2)
        .map(|v| (v[1] - v[0]).norm() / v[0].norm())
        .fold(0.0, f64::max)
}

/// The chosen branch is continuous: across the whole range, transitions
/// included, the largest step shrinks when the grid is refined (at least like
/// the square root of the spacing, as at a branch point: 0.5 for 4x, up to where
/// the grid falls near q_c), which a switch between roots would not.
#[test]
fn branch_is_continuous() {
    let p = bilayer();
    for m in p.models() {
        let coarse = max_jump(&p, m, 1e-5, 10.0, 600);
        let fine = max_jump(&p, m, 1e-5, 10.0, 2400);
        assert!(coarse < 0.3, "{}: jump {coarse}", m.name());
        assert!(
            fine < 0.75 * coarse,
            "{}: jumps {coarse} -> {fine} under 4x refinement",
            m.name()
        );
    }
    // Zoom on the transition itself.
    let qc = p.transitions(Model::ElasticSurface, &log_grid(1e-4, 1e-2, 50))[0];
    let a = max_jump(&p, Model::ElasticSurface, qc * 0.9, qc * 1.1, 200);
    let b = max_jump(&p, Model::ElasticSurface, qc * 0.9, qc * 1.1, 3200);
    assert!(b < 0.35 * a, "near q_c: {a} -> {b} under 16x refinement");
}

/// Below q0 = sqrt(k2/kappa) the three models coincide; the difference falls
/// with q, and at q0 the damping differs.
#[test]
fn models_coincide_at_low_q() {
    let p = bilayer();
    let q0 = p.q0().unwrap();
    let rel = |m: Model, q: f64| {
        let (a, b) = (membrane(&p, m, q), membrane(&p, Model::ElasticSurface, q));
        (a - b).norm() / b.norm()
    };
    for m in [Model::Director, Model::FrictionalDirector] {
        let (lo, lower) = (rel(m, 1e-5), rel(m, 1e-6));
        assert!(lo < 1e-3, "{} at q = 1e-5: {lo:e}", m.name());
        assert!(
            lower < lo / 3.0 || lower < 1e-14,
            "{}: {lo:e} -> {lower:e}",
            m.name()
        );
        let at_q0 = membrane(&p, m, q0).im / membrane(&p, Model::ElasticSurface, q0).im;
        assert!(at_q0 < 0.9, "{}: damping ratio {at_q0} at q0", m.name());
    }
    // The slaved director differs from the elastic surface by kappa^2 q^4/(k2 + kappa q^2)
    // in gamma*, i.e. like (q/q0)^2 relative to the bending part.
    let (a, b) = (
        rel(Model::Director, 0.01 * q0),
        rel(Model::Director, 0.001 * q0),
    );
    assert!(a < 1e-4 && b < a / 10.0, "{a:e} {b:e}");
}

/// The critical mu_c computed here from the overdamped roots: with w = -i x,
/// the relation is R(x) = 4x(1-x)(x^2 + mu) - mu^2 = 0 for x in (0, 1), and the
/// two real roots exist while max R > 0. Bisection on mu.
fn mu_critical_here() -> f64 {
    let max_r = |mu: f64| {
        let n = 20000;
        let (mut best, mut at) = (f64::NEG_INFINITY, 0.0);
        for i in 1..n {
            let x = i as f64 / n as f64;
            let r = 4.0 * x * (1.0 - x) * (x * x + mu) - mu * mu;
            if r > best {
                (best, at) = (r, x);
            }
        }
        // Golden-section refinement around the sampled maximum.
        let (mut a, mut b) = (at - 1.0 / n as f64, at + 1.0 / n as f64);
        let r = |x: f64| 4.0 * x * (1.0 - x) * (x * x + mu) - mu * mu;
        for _ in 0..100 {
            let (c, d) = (b - 0.618 * (b - a), a + 0.618 * (b - a));
            if r(c) > r(d) { b = d } else { a = c }
        }
        r(0.5 * (a + b)).max(best)
    };
    let (mut lo, mut hi) = (0.1, 10.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if max_r(mid) > 0.0 { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

/// The transition wave number from the solver (refined by bisection on its own
/// root classification) against mu(q_c) = mu_c solved here, for both
/// frequency-independent models; y_c = mu_c/4 against the closed form.
#[test]
fn transition_from_closed_form_condition() {
    let mu_c = mu_critical_here();
    assert!(
        (mu_c / critical_mu() - 1.0).abs() < 1e-9,
        "{mu_c} vs {}",
        critical_mu()
    );
    let p = bilayer();
    let grid = log_grid(1e-5, 10.0, 241);
    for m in [Model::ElasticSurface, Model::Director] {
        let mu = |q: f64| p.density * gamma_static(&p, m, q) / (p.viscosity.powi(2) * q);
        // mu(q) falls from the tension regime: first crossing of mu_c, by
        // bisection in ln q.
        let (mut lo, mut hi) = (1e-6_f64, 1.0_f64);
        for _ in 0..200 {
            let mid = (lo * hi).sqrt();
            if mu(mid) > mu_c { lo = mid } else { hi = mid }
        }
        let expect = (lo * hi).sqrt();
        let got = p.transitions(m, &grid);
        assert_eq!(got.len(), 1, "{}: {got:?}", m.name());
        assert!(
            (got[0] / expect - 1.0).abs() < 1e-7,
            "{}: q_c = {:e}, closed form {expect:e}",
            m.name(),
            got[0]
        );
        // Oscillatory below, overdamped above.
        assert_eq!(p.oscillatory(m, got[0] * 0.999), Some(true));
        assert_eq!(p.oscillatory(m, got[0] * 1.001), Some(false));
        let y = p.y(m, got[0], membrane(&p, m, got[0]));
        assert!((y / (mu_c / 4.0) - 1.0).abs() < 1e-6, "y_c = {y}");
    }
}

/// Frictional director: the solver's transition against the count of real
/// roots of the relation on the imaginary axis (omega = -i Gamma, where it is
/// real), evaluated here: two below q_c (membrane and fast viscous mode), none
/// above.
#[test]
fn frictional_transition_counts_real_roots() {
    let p = bilayer();
    let qc = p.transitions(Model::FrictionalDirector, &log_grid(1e-5, 10.0, 241));
    assert_eq!(qc.len(), 1, "{qc:?}");
    let qc = qc[0];
    let count = |q: f64| {
        let (rho, eta, k2, eta1) = (p.density, p.viscosity, p.k2.unwrap(), p.eta1.unwrap());
        let gv = eta * q * q / rho;
        let f = |g: f64| {
            let m = (q * q - g * rho / eta).sqrt();
            let kk = p.kappa * q * q - g * eta1;
            let gs = p.tension + k2 * kk / (k2 + kk);
            -2.0 * rho * m * g * g - gs * q.powi(3) * (m - q)
        };
        let n = 200_000;
        let v: Vec<f64> = (1..n).map(|i| f(gv * i as f64 / n as f64)).collect();
        v.windows(2)
            .filter(|w| w[0].signum() != w[1].signum())
            .count()
    };
    // The oscillatory side of this transition is below q_c (tension regime).
    assert_eq!(count(qc * (1.0 - 1e-3)), 0);
    assert_eq!(count(qc * (1.0 + 1e-3)), 2);
}

/// Every reported root satisfies the unsquared relation with the decaying m.
#[test]
fn roots_satisfy_the_relation() {
    let p = Params {
        eta0: Some(1e-6),
        ..bilayer()
    };
    for m in p.models() {
        for q in log_grid(1e-5, 10.0, 61) {
            for r in p.roots(m, q) {
                assert!(r.s.re > 0.0);
                let res = p.residual(m, q, r.omega);
                assert!(
                    res < 1e-8,
                    "{} q = {q:e}: residual {res:e} at {}",
                    m.name(),
                    r.omega
                );
            }
        }
    }
}

fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("configs")
        .join(name)
}

/// The command end to end: default output name, datasets and shapes, refusal to
/// overwrite without --force.
#[test]
fn command_writes_file() {
    let dir = std::env::temp_dir().join(format!("flicker-dispersion-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let run = |extra: &[&str]| {
        Command::new(BIN)
            .arg("dispersion")
            .arg(config("bilayer-water.toml"))
            .args(extra)
            .current_dir(&dir)
            .output()
            .unwrap()
    };
    let out = run(&[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("q_c = ") && stdout.contains("transverse viscosity"),
        "{stdout}"
    );
    let file = dir.join("results/bilayer-water-dispersion.h5");
    assert!(file.exists() && file.with_extension("svg").exists());
    let read = |n: &str| flicker::io::h5::read_f64(&file, n).unwrap();
    let (q, sq) = read("dispersion/q");
    assert_eq!(sq, [241]);
    assert_eq!(read("dispersion/frequency").1, [3, 241]);
    assert_eq!(read("dispersion/damping").1, [3, 241]);
    assert_eq!(read("dispersion/roots/damping").1[..2], [3, 241]);
    let models = flicker::io::h5::Reader::open(&file)
        .unwrap()
        .dataset_strings("dispersion/models")
        .unwrap();
    assert_eq!(
        models.unwrap(),
        ["elastic-surface", "director", "frictional-director"]
    );
    let (tq, _) = read("dispersion/transition_q");
    assert_eq!(tq.len(), 3);
    assert!(tq.iter().all(|t| *t > q[0] && *t < q[240]), "{tq:?}");
    let (g, _) = read("dispersion/damping");
    assert!(g.iter().all(|x| *x > 0.0));
    assert_eq!(read("dispersion/nondimensional/damping").1[0], 2);
    // Exists now: refused without --force (exit 2), accepted with it.
    let again = run(&[]);
    assert_eq!(again.status.code(), Some(2));
    assert!(run(&["--force"]).status.success());
    let _ = std::fs::remove_dir_all(&dir);
}
