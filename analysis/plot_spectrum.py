#!/usr/bin/env python3
"""Plot S(q) and the relaxation rates of a flicker result file with matplotlib.

usage: plot_spectrum.py RESULT.h5 [OUT.png]   (needs h5py and matplotlib)"""
import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

path = sys.argv[1]
out = sys.argv[2] if len(sys.argv) > 2 else path.rsplit(".", 1)[0] + ".png"
with h5py.File(path, "r") as f:
    panels = [g for g in ("spectrum", "correlation") if g in f]
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4.2), squeeze=False)
    for ax, g in zip(axes[0], panels):
        d = f[g]
        q = np.asarray(d["q"])
        y, e, t = ("S", "S_err", "S_theory") if g == "spectrum" else ("rate", "rate_err", "rate_theory")
        ax.errorbar(q, d[y], yerr=d[e], fmt=".", ms=3, label="flicker")
        ax.loglog(q, d[t], "-", label="theory")
        ax.set_xlabel("q")
        ax.set_ylabel("S(q)" if g == "spectrum" else "relaxation rate")
        ax.legend()
    fig.suptitle(f.attrs["scene_name"] if "scene_name" in f.attrs else path)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
print(out)
