use flicker::integrate::{Fields, Gap};
use flicker::noise::Noise;
use flicker::plan::Plan;
use std::hint::black_box;
use std::time::Instant;

const SCENE: &str = r#"
[membrane]
model = "elastic-surface"
kappa = 20.0
tension = 0.0

[box]
n = 256
length = 1600.0

[dynamics]
kinetics = "rouse"
friction = 1.0e-3
integrator = "exact"
dt = 0.01

[run]
steps = 200000
replicas = 2
seed = 7

[observe.spectrum]
every = 50

[observe.correlation]
every = 50
max_lag = 40
"#;

fn cpu() -> f64 {
    let mut ts = libc_ts { s: 0, ns: 0 };
    unsafe { clock_gettime(3, &mut ts) };
    ts.s as f64 + ts.ns as f64 * 1e-9
}
#[repr(C)]
struct libc_ts {
    s: i64,
    ns: i64,
}
unsafe extern "C" {
    fn clock_gettime(c: i32, t: *mut libc_ts) -> i32;
}

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(256);
    let trials: usize = std::env::args()
        .nth(2)
        .map(|s| s.parse().unwrap())
        .unwrap_or(15);
    let text = SCENE.replace("n = 256", &format!("n = {n}"));
    let p = Plan::new(flicker::scene::parse(&text, "b", "b", &[]).unwrap()).unwrap();
    let ms = &p.modes;
    let modes = ms.len();
    let normals = 2 * ms.n_complex + (modes - ms.n_complex);
    let mut x = Fields::zeros(1, modes);
    let mut noise = Noise::for_replica(1, 0);
    let mut buf = vec![0.0; normals];
    if std::env::var("DSTATS").is_ok() {
        // through the public integrator: rebuild the map
        let m = flicker::integrate::exact::AffineMaps::exact(&p.ops, ms, p.model.kt(), 50.0 * 0.01);
        let d = &m.blocks[0].d.data;
        let z = d.iter().filter(|&&v| v == 0.0).count();
        let sub = d
            .iter()
            .filter(|&&v| v != 0.0 && v.abs() < f64::MIN_POSITIVE)
            .count();
        let chunks = d[..ms.n_complex].chunks(128).count();
        let zc = d[..ms.n_complex]
            .chunks(128)
            .filter(|c| c.iter().all(|&v| v == 0.0))
            .count();
        let nzc = d[..ms.n_complex]
            .chunks(128)
            .filter(|c| c.iter().all(|&v| v != 0.0))
            .count();
        println!(
            "modes {modes}: d zero {z}, subnormal {sub}; chunks {chunks}: all-zero {zc}, all-nonzero {nzc}"
        );
        return;
    }
    let reps = ((0.1 / (modes as f64 * 2.5e-9)) as usize).max(3);
    if let Some(only) = std::env::var("ONLY")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
    {
        for _ in 0..trials * reps {
            match only {
                0 => {
                    noise.fill(&mut buf);
                    black_box(&mut buf);
                }
                1 => p.integrator.advance(&mut x, Gap::Steps(50), &mut noise),
                _ => p.equilibrium.apply(&mut x, ms.n_complex, &mut noise),
            }
        }
        return;
    }
    const K: usize = 7;
    let bvec: Vec<f64> = (0..modes).map(|i| 1.0 + i as f64 * 1e-6).collect();
    let mut big = vec![0.0; 2 * modes];
    let mut best = [f64::INFINITY; K];
    let mut bestc = [f64::INFINITY; K];
    for _ in 0..trials {
        for k in 0..K {
            let (t0, c0) = (Instant::now(), cpu());
            for _ in 0..reps {
                match k {
                    0 => {
                        noise.fill(&mut buf);
                        black_box(&mut buf);
                    }
                    1 => p.integrator.advance(&mut x, Gap::Steps(50), &mut noise),
                    2 => p.equilibrium.apply(&mut x, ms.n_complex, &mut noise),
                    3 => {
                        noise.fill_chunks(&mut big, 128, |at, z| sp(z, &bvec[at / 2..]));
                    }
                    4 => {
                        noise.fill_chunks(&mut big, 256, |at, z| sp(z, &bvec[at / 2..]));
                    }
                    5 => {
                        noise.fill_chunks(&mut big, 512, |at, z| sp(z, &bvec[at / 2..]));
                    }
                    _ => {
                        noise.fill_chunks(&mut big, 256, |at, z| sd(z, &bvec[at / 2..]));
                    }
                }
            }
            let w = t0.elapsed().as_secs_f64() / reps as f64;
            let c = (cpu() - c0) / reps as f64;
            best[k] = best[k].min(w);
            bestc[k] = bestc[k].min(c);
        }
    }
    assert!(x.all_finite());
    let ns = |s: f64| s / modes as f64 * 1e9;
    for k in 3..K {
        println!(
            "variant {k}: wall {:.3} cpu {:.3} ns/mode  ({:.3} x floor cpu)",
            ns(best[k]),
            ns(bestc[k]),
            bestc[k] / bestc[0]
        );
    }
    println!(
        "n={n} wall ns/mode: floor {:.3} upd {:.3} static {:.3} | upd/floor {:.1}% static/floor {:.3}",
        ns(best[0]),
        ns(best[1]),
        ns(best[2]),
        100.0 * best[0] / best[1],
        best[2] / best[0]
    );
    println!(
        "n={n} cpu  ns/mode: floor {:.3} upd {:.3} static {:.3} | upd/floor {:.1}% static/floor {:.3}",
        ns(bestc[0]),
        ns(bestc[1]),
        ns(bestc[2]),
        100.0 * bestc[0] / bestc[1],
        bestc[2] / bestc[0]
    );
}

#[inline(always)]
fn sp(z: &mut [f64], b: &[f64]) {
    for (z, &bb) in z.chunks_exact_mut(2).zip(b) {
        z[0] *= bb;
        z[1] *= bb;
    }
}
#[inline(always)]
fn sd(z: &mut [f64], b: &[f64]) {
    let (z8, zr) = z.as_chunks_mut::<8>();
    let (b4, br) = b.as_chunks::<4>();
    for (z, b) in z8.iter_mut().zip(b4) {
        for j in 0..8 {
            z[j] *= b[j / 2];
        }
    }
    let br = &b[b4.len().min(z8.len()) * 4..];
    let _ = br;
    for (z, &bb) in zr.chunks_exact_mut(2).zip(br) {
        z[0] *= bb;
        z[1] *= bb;
    }
}
#[allow(dead_code)]
pub fn dstats(p: &Plan) {
    let _ = p;
}
