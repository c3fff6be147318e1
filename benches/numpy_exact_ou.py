#!/usr/bin/env python3
"""Reference: the vectorised numpy exact-OU loop, x <- x*d + b*(z1 + 1j*z2), on the
same number of complex modes as benches/throughput.rs (n = 256: 32769 packed modes).
numpy's elementwise code is single-threaded, so the rate is per core. Times are
the thread's on-CPU time (time.thread_time): the machine is shared, as in
benches/throughput.rs, which runs this script side by side.

    python3 benches/numpy_exact_ou.py          (needs numpy; not a project dependency)
"""
import time

import numpy as np

N = 256
MODES = N * N // 2 + 1  # packed modes of the n = 256 grid (q = 0 pinned)
SECONDS = 1.5


def coefficients(rng):
    d = np.exp(-rng.uniform(0.01, 5.0, MODES))
    b = np.sqrt((1.0 - d * d) / 2.0)
    return d, b


def naive(x, d, b, rng, reps):
    for _ in range(reps):
        x = x * d + b * (rng.standard_normal(MODES) + 1j * rng.standard_normal(MODES))
    return x


def in_place(x, d, b, rng, reps):
    """Preallocated buffers, no temporaries: the fastest numpy form we know."""
    z = np.empty(2 * MODES)
    xr = x.view(np.float64)  # interleaved re, im
    d2 = np.repeat(d, 2)
    b2 = np.repeat(b, 2)
    for _ in range(reps):
        rng.standard_normal(out=z)
        z *= b2
        xr *= d2
        xr += z
    return x


def rate(f, reps, trials=3):
    best = 0.0
    for t in range(trials):
        rng = np.random.default_rng(12345 + t)
        d, b = coefficients(rng)
        x = np.zeros(MODES, dtype=np.complex128)
        t0 = time.thread_time()
        x = f(x, d, b, rng, reps)
        s = time.thread_time() - t0
        assert np.isfinite(x).all()
        best = max(best, reps * MODES / s)
    return best


def main():
    rng = np.random.default_rng(0)
    d, b = coefficients(rng)
    x = np.zeros(MODES, dtype=np.complex128)
    t0 = time.thread_time()
    naive(x, d, b, rng, 20)  # warm-up and calibration
    reps = max(10, int(SECONDS / ((time.thread_time() - t0) / 20)))
    t0 = time.thread_time()
    z = np.empty(2 * MODES)
    for _ in range(reps):
        rng.standard_normal(out=z)
    ns_normal = (time.thread_time() - t0) / (reps * 2 * MODES) * 1e9
    r_naive = rate(naive, reps)
    r_inplace = rate(in_place, reps)
    print(f"numpy {np.__version__}, {MODES} complex modes, {reps} updates per measurement, best of 3")
    print(f"numpy standard_normal alone: {ns_normal:.3f} ns/normal")
    print(f"{'naive  x = x*d + b*(z1 + 1j*z2)':<40} {r_naive:.4e} complex mode-updates/s per core")
    print(f"{'in place, preallocated':<40} {r_inplace:.4e} complex mode-updates/s per core")
    print(f"numpy per core (best form): {max(r_naive, r_inplace):.4e}")


if __name__ == "__main__":
    main()
