#!/usr/bin/env python3
"""Publication-style plots of every observable in a flicker result file.

usage: plot.py RESULT.h5 [OUT.png]      (pip install -r analysis/requirements.txt)

One panel per observable present: S(q) with theory; relaxation rates (phonons too,
and the statics' first cumulant); the MSD with
the finite-box theory and the infinite-sheet power law; -ln S(k,t) against t on
log-log axes (slope = stretched exponent) with the fitted line; the step response
against (C(0) - C(t))/kT."""
import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402


def spectrum(ax, g):
    q = g["q"][()]
    ax.errorbar(q, g["S"][()], yerr=g["S_err"][()], fmt=".", ms=3, label="flicker")
    ax.loglog(q, g["S_theory"][()], "-", lw=1, label="theory")
    for ch in ["director", "director_L", "director_T"]:
        if ch in g:
            ax.errorbar(q, g[ch][()], yerr=g[ch + "_err"][()], fmt=".", ms=3, label=ch)
            ax.loglog(q, g[ch + "_theory"][()], "-", lw=1, color="gray")
    ax.set(xlabel="$q$", ylabel=r"$S(q)=\langle|h_q|^2\rangle/A$", title="static spectrum")


def correlation(ax, g):
    """The height's rates and, for tethered scenes with `phonons`, u_L's and u_T's;
    dashed: the first cumulant kT Lambda/S of the measured statics, when present."""
    subs = [("h", g)] + [(k, g[k]) for k in ("phonon_L", "phonon_T") if k in g]
    for name, s in subs:
        q, r = s["q"][()], s["rate"][()]
        ok = np.isfinite(r)
        label = name
        if "dynamic_exponent" in s:
            label += f", z = {s['dynamic_exponent'][0]:.3f} ± {s['dynamic_exponent_err'][0]:.3f}"
        line = ax.errorbar(q[ok], r[ok], yerr=s["rate_err"][()][ok], fmt=".", ms=3, label=label)
        c = line[0].get_color()
        ax.loglog(q, s["rate_theory"][()], "-", lw=1, color=c, alpha=0.6)
        if "rate_prediction" in s:
            ax.loglog(q, s["rate_prediction"][()], "--", lw=1, color=c)
    ax.plot([], [], "k-", lw=1, alpha=0.6, label="harmonic theory")
    if any("rate_prediction" in s for _, s in subs):
        ax.plot([], [], "k--", lw=1, label="first cumulant of the statics")
    ax.set(xlabel="$q$", ylabel=r"$\Gamma(q)$", title="relaxation rate")


def msd(ax, g):
    t = g["t"][()][1:]
    ax.errorbar(t, g["dh2"][()][1:], yerr=g["dh2_err"][()][1:], fmt=".", ms=3, label="flicker")
    ax.loglog(t, g["dh2_theory"][()][1:], "-", lw=1, label="finite-box theory")
    if "dh2_asymptotic" in g:
        ax.loglog(t, g["dh2_asymptotic"][()][1:], "--", lw=1,
                  label=f"$\\propto t^{{{g.attrs['asymptote_exponent']:.3g}}}$")
    ax.set(xlabel="$t$", ylabel=r"$\langle \delta h^2(t)\rangle$", title="mean-square displacement")


def scattering(ax, g):
    t = g["t"][()]
    for i, k in enumerate(g["k"][()]):
        s, e = g["S"][()][i], g["S_err"][()][i]
        ok = (s > 0) & (s < 1)
        line = ax.errorbar(t[ok], -np.log(s[ok]), yerr=e[ok] / s[ok], fmt=".", ms=3, label=f"k = {k:g}")
        a, gam = g["fit_alpha"][()][i], g["fit_gamma"][()][i]
        tw = t[(t >= g["fit_t_min"][0]) & (t <= g["fit_t_max"][0])]
        ax.loglog(tw, (gam * tw) ** a, "-", lw=1, color=line[0].get_color(), label=f"fit α = {a:.3f}")
    ax.set(xlabel="$t$", ylabel=r"$-\ln S(k,t)$", title="intermediate scattering")


def response(ax, g):
    t = g["t"][()]
    for i, q in enumerate(g["q"][()][:4]):
        line = ax.plot(t, g["R"][()][i], "-", lw=1, label=f"R, q = {q:.3g}")
        ax.errorbar(t, g["from_correlation"][()][i], yerr=g["from_correlation_err"][()][i], fmt=".", ms=3,
                    color=line[0].get_color())
    ax.set(xlabel="$t$", ylabel="response per unit force", title="FDT: R (lines) vs (C(0)-C(t))/kT (points)")


PANELS = {"spectrum": spectrum, "correlation": correlation, "msd": msd, "scattering": scattering, "response": response}


def main(path, out):
    with h5py.File(path, "r") as f:
        groups = [g for g in PANELS if g in f]
        fig, axes = plt.subplots(1, len(groups), figsize=(4.8 * len(groups), 4.0), squeeze=False)
        for ax, name in zip(axes[0], groups):
            PANELS[name](ax, f[name])
            ax.legend(fontsize=7)
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        name = f.attrs.get("scene_name", path)
        fig.suptitle(name.decode() if isinstance(name, bytes) else name)
        fig.tight_layout()
        fig.savefig(out, dpi=130)
    print(out)


if __name__ == "__main__":
    if len(sys.argv) < 2:
        print(__doc__)
        sys.exit(2)
    main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else sys.argv[1].rsplit(".", 1)[0] + ".png")
