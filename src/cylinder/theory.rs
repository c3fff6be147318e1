//! Foltin's closed forms for the unit cylinder (seed 001, eqs. 16, 22-26, Table I),
//! written as printed, and the operator the simulation composes from eqs. 12, 18
//! and 19 instead (docs/cylinder.md). Lengths are in units of the radius R,
//! energies in kappa, rates in lambda kappa / R^4.

/// Foltin eq. 24 (= eq. 22 expanded): alpha/lambda of mode (n, q) with local area
/// conservation, or eq. 23 (plus the dp term, tension sigma = 1/2 + dp of eq. 16)
/// without it.
pub fn rate_eq24(n: f64, q: f64, dp: f64, conserve: bool) -> f64 {
    let k2 = n * n + q * q;
    let bracket = (n * n - 1.0).powi(2) + 2.0 * n * n * q * q + q.powi(4) + dp * (k2 - 1.0);
    if conserve {
        k2 / (1.0 + k2) * bracket
    } else {
        bracket
    }
}

/// Second variation of the energy per area (units kappa / R^4) from the force of
/// eq. 18, symbol by symbol: d_psi^2 -> -n^2, d_z^2 -> -q^2, so
/// Delta^2 + 2 d_psi^2 + 1 - dp (Delta + 1).
pub fn stiffness(n: f64, q: f64, dp: f64) -> f64 {
    let lap = -(n * n + q * q);
    let dpsi2 = -(n * n);
    lap * lap + 2.0 * dpsi2 + 1.0 - dp * (lap + 1.0)
}

/// Normal mobility over lambda from eq. 12: 1 - K (-Delta + K^2)^-1 K with the
/// unit cylinder's mean curvature K = 1 (eq. 19 with phi eliminated); 1 without
/// local area conservation.
pub fn mobility(n: f64, q: f64, conserve: bool) -> f64 {
    if !conserve {
        return 1.0;
    }
    let k_curv = 1.0;
    let minus_lap = n * n + q * q;
    1.0 - k_curv * k_curv / (minus_lap + k_curv * k_curv)
}

/// The modes a run keeps: (0, 0) is the uniform radius change (frozen by local
/// area conservation: zero mobility), (1, 0) a rigid translation (zero energy).
pub fn is_kept(n: u64, m: u64, conserve: bool) -> bool {
    !(m == 0 && (n == 1 || (n == 0 && conserve)))
}

/// Which bands of the infinite cylinder are unstable (growth or marginal at
/// q -> 0): `n = 0` for dp >= 1, `n = +-1` for dp <= -2, `|n| = k` for
/// dp <= 1 - k^2 (k >= 2). Empty inside the stable interval -2 < dp < 1.
pub fn unstable_bands(dp: f64) -> Vec<String> {
    let mut b = vec![];
    if dp >= 1.0 {
        b.push("n = 0".to_string());
    }
    if dp <= -2.0 {
        b.push("n = +-1".to_string());
    }
    let mut k = 2u64;
    while dp <= 1.0 - (k * k) as f64 {
        b.push(format!("|n| = {k}"));
        k += 1;
    }
    b
}

/// One row of Foltin's Table I: the leading order in q of alpha/lambda for band
/// |n|, without and with local area conservation, at pressure dp (Table I is dp = 0).
pub struct TableRow {
    pub band: &'static str,
    pub n: u64,
    /// Text of the leading term and its coefficient; `q2` says whether it multiplies q^2.
    pub without: (String, f64, bool),
    pub with: (String, f64, bool),
}

/// Table I (eqs. 25, 26 and the |n| > 1 expansion), generalised to dp.
pub fn table_i(dp: f64) -> Vec<TableRow> {
    let c2 = 4.0 / 5.0 * 3.0 * (3.0 + dp);
    vec![
        TableRow {
            band: "0 peristaltic",
            n: 0,
            without: (format!("{} + ...", g(1.0 - dp)), 1.0 - dp, false),
            with: (format!("{} q^2 + ...", g(1.0 - dp)), 1.0 - dp, true),
        },
        TableRow {
            band: "+-1 kink",
            n: 1,
            without: (format!("{} q^2 + ...", g(2.0 + dp)), 2.0 + dp, true),
            with: (
                format!("{} q^2 + ...", g((2.0 + dp) / 2.0)),
                (2.0 + dp) / 2.0,
                true,
            ),
        },
        TableRow {
            band: "+-2",
            n: 2,
            without: (
                format!("{} + ...", g(3.0 * (3.0 + dp))),
                3.0 * (3.0 + dp),
                false,
            ),
            with: (format!("4/5 x {} + ...", g(3.0 * (3.0 + dp))), c2, false),
        },
    ]
}

fn g(x: f64) -> String {
    let s = format!("{x:.6}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The composed operator (eqs. 12, 18, 19) is eq. 22/24 for every mode and dp.
    #[test]
    fn composed_operator_is_eq24() {
        for n in 0..6 {
            for j in 0..20 {
                let q = 0.17 * j as f64;
                for dp in [-3.5, -2.0, -0.7, 0.0, 0.5, 1.0, 2.0] {
                    for c in [false, true] {
                        let a = mobility(n as f64, q, c) * stiffness(n as f64, q, dp);
                        let b = rate_eq24(n as f64, q, dp, c);
                        assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()), "{n} {q} {dp}");
                    }
                }
            }
        }
    }

    /// Table I at dp = 0: 1, q^2; 2 q^2, q^2; 9, 4/5 x 9, and the leading terms are
    /// the q -> 0 limits of eq. 24.
    #[test]
    fn table_i_is_the_small_q_limit() {
        let t = table_i(0.0);
        assert_eq!(
            [
                t[0].without.1,
                t[0].with.1,
                t[1].without.1,
                t[1].with.1,
                t[2].without.1
            ],
            [1.0, 1.0, 2.0, 1.0, 9.0]
        );
        assert!((t[2].with.1 - 36.0 / 5.0).abs() < 1e-12);
        for dp in [-1.5, 0.0, 0.6] {
            let q = 1e-4;
            for row in table_i(dp) {
                for (c, (_, coef, q2)) in [(false, &row.without), (true, &row.with)] {
                    let exact = rate_eq24(row.n as f64, q, dp, c);
                    let lead = if *q2 { coef * q * q } else { *coef };
                    assert!((exact / lead - 1.0).abs() < 1e-6, "{} {c} {dp}", row.band);
                }
            }
        }
    }

    /// Each boundary: just inside stable, on it and beyond unstable, with the band named.
    #[test]
    fn stability_boundaries() {
        assert!(unstable_bands(0.999_999).is_empty());
        assert!(unstable_bands(-1.999_999).is_empty());
        assert_eq!(unstable_bands(1.0), ["n = 0"]);
        assert_eq!(unstable_bands(1.5), ["n = 0"]);
        assert_eq!(unstable_bands(-2.0), ["n = +-1"]);
        assert_eq!(unstable_bands(-2.9), ["n = +-1"]);
        assert_eq!(unstable_bands(-3.0), ["n = +-1", "|n| = 2"]);
        assert_eq!(unstable_bands(-8.5), ["n = +-1", "|n| = 2", "|n| = 3"]);
        // The bands agree with the sign of eq. 24 near q = 0 (and at the roton q^2 = 1 + sqrt 2).
        for dp in [-8.5, -3.2, -2.2, -1.9, 0.9, 1.1] {
            let b = unstable_bands(dp);
            assert_eq!(
                rate_eq24(0.0, 1e-3, dp, true) < 0.0,
                b.contains(&"n = 0".into())
            );
            assert_eq!(
                rate_eq24(1.0, 1e-3, dp, true) < 0.0,
                b.contains(&"n = +-1".into())
            );
            assert_eq!(
                rate_eq24(2.0, 1e-3, dp, true) < 0.0,
                b.contains(&"|n| = 2".into())
            );
        }
        let dpr = -2.0 * (1.0 + 2f64.sqrt());
        assert!(rate_eq24(0.0, (1.0 + 2f64.sqrt()).sqrt(), dpr, true).abs() < 1e-12);
    }
}
