//! Complex polynomials (coefficients in ascending order) and their roots by the
//! Aberth–Ehrlich iteration, started on the circles of the Newton polygon so that
//! roots many decades apart (a fast director next to a slow membrane) converge
//! together, then polished by Newton steps.

use num_complex::Complex64 as C;

/// A polynomial sum_k c_k z^k.
#[derive(Clone, Debug, PartialEq)]
pub struct Poly(pub Vec<C>);

impl Poly {
    pub fn constant(c: C) -> Self {
        Poly(vec![c])
    }
    pub fn real(c: &[f64]) -> Self {
        Poly(c.iter().map(|&x| C::new(x, 0.0)).collect())
    }
    pub fn degree(&self) -> usize {
        self.0.len().saturating_sub(1)
    }
    pub fn add(&self, o: &Poly) -> Poly {
        let n = self.0.len().max(o.0.len());
        let at = |p: &Poly, k: usize| p.0.get(k).copied().unwrap_or_default();
        Poly((0..n).map(|k| at(self, k) + at(o, k)).collect())
    }
    pub fn scale(&self, s: C) -> Poly {
        Poly(self.0.iter().map(|c| c * s).collect())
    }
    pub fn mul(&self, o: &Poly) -> Poly {
        if self.0.is_empty() || o.0.is_empty() {
            return Poly(vec![]);
        }
        let mut out = vec![C::default(); self.0.len() + o.0.len() - 1];
        for (i, a) in self.0.iter().enumerate() {
            for (j, b) in o.0.iter().enumerate() {
                out[i + j] += a * b;
            }
        }
        Poly(out)
    }
    /// Multiply by z^k.
    pub fn shift(&self, k: usize) -> Poly {
        let mut v = vec![C::default(); k];
        v.extend_from_slice(&self.0);
        Poly(v)
    }
    /// p(z) and p'(z) by Horner's rule.
    pub fn eval2(&self, z: C) -> (C, C) {
        let mut p = C::default();
        let mut d = C::default();
        for c in self.0.iter().rev() {
            d = d * z + p;
            p = p * z + c;
        }
        (p, d)
    }
    pub fn eval(&self, z: C) -> C {
        self.eval2(z).0
    }
    /// Drop exactly-zero leading coefficients.
    fn trimmed(&self) -> Poly {
        let mut v = self.0.clone();
        while v.last().is_some_and(|c| *c == C::default()) {
            v.pop();
        }
        Poly(v)
    }

    /// All roots (with multiplicity). Exactly-zero low coefficients give exact zero
    /// roots. Returns None if the iteration produced non-finite numbers.
    pub fn roots(&self) -> Option<Vec<C>> {
        let p = self.trimmed();
        let zeros = p.0.iter().take_while(|c| **c == C::default()).count();
        let p = Poly(p.0[zeros..].to_vec());
        let n = p.degree();
        let mut out = vec![C::default(); zeros];
        if n == 0 {
            return Some(out);
        }
        let mut z = initial_guesses(&p);
        let dp = derivative(&p);
        let mut done = vec![false; n];
        for _ in 0..2000 {
            for i in 0..n {
                if done[i] {
                    continue;
                }
                let (v, d) = p.eval2(z[i]);
                if v == C::default() {
                    done[i] = true;
                    continue;
                }
                let w = v / d;
                let sum: C = (0..n)
                    .filter(|&j| j != i)
                    .map(|j| (z[i] - z[j]).inv())
                    .sum();
                let step = w / (C::new(1.0, 0.0) - w * sum);
                if !step.is_finite() {
                    // Coincident estimates or a zero derivative: nudge and retry.
                    z[i] *= C::new(1.0 + 1e-3, 1e-3);
                    continue;
                }
                z[i] -= step;
                if step.norm() <= 4.0 * f64::EPSILON * z[i].norm() {
                    done[i] = true;
                }
            }
            if done.iter().all(|d| *d) {
                break;
            }
        }
        for zi in z.iter_mut() {
            *zi = polish(&p, &dp, *zi);
        }
        if z.iter().any(|r| !r.is_finite()) {
            return None;
        }
        out.extend(z);
        Some(out)
    }
}

/// p'(z).
pub fn derivative(p: &Poly) -> Poly {
    Poly(
        p.0.iter()
            .enumerate()
            .skip(1)
            .map(|(k, c)| c * k as f64)
            .collect(),
    )
}

/// A few Newton steps on p, kept only while they reduce |p|.
pub fn polish(p: &Poly, dp: &Poly, mut z: C) -> C {
    let mut best = p.eval(z).norm();
    for _ in 0..8 {
        let d = dp.eval(z);
        if d == C::default() || best == 0.0 {
            break;
        }
        let cand = z - p.eval(z) / d;
        let v = p.eval(cand).norm();
        if v.is_nan() || v >= best {
            break;
        }
        z = cand;
        best = v;
    }
    z
}

/// Starting points on the circles of the Newton polygon (upper convex hull of
/// (k, ln|c_k|)): each edge from k_a to k_b holds k_b - k_a roots of modulus
/// about (|c_a|/|c_b|)^(1/(k_b - k_a)).
fn initial_guesses(p: &Poly) -> Vec<C> {
    let n = p.degree();
    let pts: Vec<(usize, f64)> =
        p.0.iter()
            .enumerate()
            .filter(|(_, c)| c.norm() > 0.0)
            .map(|(k, c)| (k, c.norm().ln()))
            .collect();
    let mut hull: Vec<(usize, f64)> = Vec::new();
    for &pt in &pts {
        while hull.len() >= 2 {
            let (a, b) = (hull[hull.len() - 2], hull[hull.len() - 1]);
            // Remove b if it lies on or below the segment a -> pt.
            let cross =
                (b.0 as f64 - a.0 as f64) * (pt.1 - a.1) - (b.1 - a.1) * (pt.0 as f64 - a.0 as f64);
            if cross >= 0.0 {
                hull.pop();
            } else {
                break;
            }
        }
        hull.push(pt);
    }
    let mut z = Vec::with_capacity(n);
    for w in hull.windows(2) {
        let (ka, la) = w[0];
        let (kb, lb) = w[1];
        let m = kb - ka;
        let r = ((la - lb) / m as f64).exp();
        for j in 0..m {
            let th = 2.0 * std::f64::consts::PI * (j as f64 + 0.25) / m as f64
                + 2.0 * std::f64::consts::PI * ka as f64 / n as f64
                + 0.4;
            z.push(C::from_polar(r, th));
        }
    }
    z
}

#[cfg(test)]
mod tests {
    use super::*;

    fn from_roots(r: &[C]) -> Poly {
        r.iter().fold(Poly::real(&[1.0]), |p, &x| {
            p.mul(&Poly(vec![-x, C::new(1.0, 0.0)]))
        })
    }

    #[test]
    fn finds_roots_decades_apart() {
        let want = [
            C::new(1e-6, -2e-6),
            C::new(-3.0, 0.5),
            C::new(2.0, -1.0),
            C::new(0.0, -4e5),
            C::new(7e3, 1.0),
        ];
        let got = from_roots(&want).roots().unwrap();
        for w in want {
            let best = got
                .iter()
                .map(|g| (g - w).norm() / w.norm())
                .fold(f64::INFINITY, f64::min);
            assert!(best < 1e-9, "{w}: {got:?}");
        }
    }

    #[test]
    fn zero_roots_and_constants() {
        let p = Poly::real(&[0.0, 0.0, -1.0, 1.0]);
        let mut r: Vec<f64> = p.roots().unwrap().iter().map(|z| z.re).collect();
        r.sort_by(f64::total_cmp);
        assert_eq!(r[..2], [0.0, 0.0]);
        assert!((r[2] - 1.0).abs() < 1e-14);
        assert!(Poly::real(&[3.0]).roots().unwrap().is_empty());
    }
}
