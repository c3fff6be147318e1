#!/usr/bin/env python3
"""How much the rate fit's window moves a tethered dynamic exponent z.

    python analysis/fit_window_bias.py RESULT.h5 [RESULT.h5 ...] [--lo 0.19] [--split 0.45]

RESULT.h5: files of a correlation run with `observe.correlation.statics` (all with the
same scene and statics file; seeds combined with weights 1/err^2 per bin). Prints:

- the scaling function f(u) = ln C/C(0) at u = Gamma_1 t, averaged over the dense bins
  (window >= 30 lags, q in [lo, split]), where every estimator agrees;
- the bias of z each estimator would have if every bin decayed as f, sampled at that
  bin's own lags: the former one (slope over the lags inside Gamma_1 t <= 2), a
  continuous window on the piecewise-linear interpolant, and the continuous window on
  the piecewise-quadratic interpolant (flicker's since 2026-12-22);
- z of the files' `rate` (and of Gamma_1) below and above `split`, with fixed weights
  modes x Gamma_1 as the observer uses, and Gamma/Gamma_1 in q bands.

docs/tethered-measurements.md, "The fit window", has the numbers of the 128^2 Rouse scene.
"""
import argparse

import h5py
import numpy as np

GX = np.array([-np.sqrt(0.6), 0.0, np.sqrt(0.6)])
GW = np.array([5.0, 8.0, 5.0]) / 9.0


def slope_lags(y, end):
    """Former estimator: least-squares slope of y over the lags 0..floor(end)."""
    x = np.arange(int(np.floor(end)) + 1, dtype=float)
    y = np.asarray(y[: len(x)])
    return -((x - x.mean()) * (y - y.mean())).sum() / ((x - x.mean()) ** 2).sum()


def slope_continuous(y, end, order):
    """Continuous least-squares slope over [0, end] (in lags) of the piecewise-linear
    (order 1) or piecewise-quadratic (order 2; segment [l, l+1] from lags l..l+2, or the
    last three) interpolant of y."""
    iy = ixy = 0.0
    l = 0
    while l < end:
        a, b = float(l), min(l + 1.0, end)
        x = 0.5 * (a + b) + 0.5 * (b - a) * GX
        if order == 1:
            v = y[l] + (x - l) * (y[l + 1] - y[l])
        else:
            k = min(l, len(y) - 3)
            s = x - k
            v = (y[k] * (s - 1) * (s - 2) / 2 - y[k + 1] * s * (s - 2)
                 + y[k + 2] * s * (s - 1) / 2)
        iy += 0.5 * (b - a) * (GW * v).sum()
        ixy += 0.5 * (b - a) * (GW * v * x).sum()
        l += 1
    return -(ixy - 0.5 * end * iy) / (end ** 3 / 12.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--lo", type=float, default=0.19)
    ap.add_argument("--split", type=float, default=0.45)
    args = ap.parse_args()
    cs = [h5py.File(f, "r")["correlation"] for f in args.files]
    c = cs[0]
    q, g1, lags = c["q"][:], c["rate_prediction"][:], c["fit_lags"][:]
    modes = c["modes"][:].astype(float)
    t = c["t"][:]
    dt = t[1] - t[0]
    hi = float(c["dynamic_exponent_q_max"][0])
    rates = np.array([x["rate"][:] for x in cs])
    errs = np.array([x["rate_err"][:] for x in cs])
    w = 1.0 / errs ** 2
    rate = (rates * w).sum(0) / w.sum(0)
    rate_err = w.sum(0) ** -0.5
    ccv = np.mean([x["C_cv"][:] if "C_cv" in x else x["C"][:] for x in cs], axis=0)

    with np.errstate(invalid="ignore", divide="ignore"):
        dense = (lags >= 30) & (q >= args.lo) & (q <= args.split)
        us = np.linspace(0.0, 2.0, 2001)
        f = np.mean([np.interp(us, g1[b] * t, np.log(ccv[b] / ccv[b, 0]))
                     for b in np.where(dense)[0]], axis=0)
    print(f"f(u) over {dense.sum()} dense bins: f(0.5) = {np.interp(0.5, us, f):.4f}, "
          f"f(1) = {np.interp(1.0, us, f):.4f}, f(2) = {f[-1]:.4f} (one exponential: -u)")
    tail = (f[-1] - f[-11]) / (us[-1] - us[-11])

    def f_at(u):
        return np.where(u <= 2.0, np.interp(u, us, f), f[-1] + (u - 2.0) * tail)

    inside = (lags > 0) & (q >= args.lo) & (q <= hi) & (rate > 0) & (2 / (g1 * dt) + 2 < len(t))

    def zfit(r, sel):
        wt = modes[sel] * g1[sel]
        x, y = np.log(q[sel]), np.log(r[sel])
        xm, ym = (wt * x).sum() / wt.sum(), (wt * y).sum() / wt.sum()
        a = wt * (x - xm) / (wt * (x - xm) ** 2).sum()
        return (a * (y - ym)).sum(), np.sqrt((a ** 2 * (rate_err[sel] / r[sel]) ** 2).sum())

    parts = {"lower": (args.lo, args.split), "upper": (args.split, hi), "whole": (args.lo, hi)}
    for name, (a, b) in parts.items():
        sel = inside & (q >= a) & (q <= b)
        biased = {k: np.full(len(q), np.nan) for k in ("lags", "linear", "quadratic")}
        for i in np.where(sel)[0]:
            end = 2.0 / (g1[i] * dt)
            y = f_at(g1[i] * dt * np.arange(int(end) + 3))
            biased["lags"][i] = slope_lags(y, end) / (g1[i] * dt) * g1[i]
            biased["linear"][i] = slope_continuous(y, end, 1) / (g1[i] * dt) * g1[i]
            biased["quadratic"][i] = slope_continuous(y, end, 2) / (g1[i] * dt) * g1[i]
        z1, _ = zfit(g1, sel)
        zr, zre = zfit(rate, sel)
        bias = ", ".join(f"{k} {zfit(v, sel)[0] - z1:+.4f}" for k, v in biased.items())
        print(f"{name:5s} ({sel.sum():3d} bins): z = {zr:.4f} +- {zre:.4f}, z(Gamma_1) = {z1:.4f}, "
              f"excess {zr - z1:+.4f}; bias of z under f: {bias}")

    print("q band          bins  Gamma_1 dt       Gamma/Gamma_1")
    edges = np.unique(np.r_[np.geomspace(args.lo, q[lags > 0].max() * 1.0001, 12)])
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (lags > 0) & (q >= a) & (q < b) & (rate > 0)
        if not sel.any():
            continue
        x, xe = rate[sel] / g1[sel], rate_err[sel] / g1[sel]
        wt = 1 / xe ** 2
        print(f"{a:.3f}-{b:.3f} {sel.sum():6d}  {g1[sel].min() * dt:.3f}-{g1[sel].max() * dt:.3f}"
              f"   {(x * wt).sum() / wt.sum():.4f} +- {wt.sum() ** -0.5:.4f}")


if __name__ == "__main__":
    main()
