"""Baseline for docs/benchmarks.md: the spiral's closed-form V + grad V in numpy, one state per call.

Same setting as crates/reach-value/benches/value.rs (sigma = 0.5, omega = 2,
ball centre (0, -1), radius 0.3, eta = 0.01, Lyapunov-level horizon with P = I, 64 grid intervals).
The grid is vectorised; the bracketed minimum is refined by 40 golden-section steps, as a
straightforward numpy port would. Run: python3 docs/bench/numpy_closed_form.py
"""
import math
import time

import numpy as np

SIGMA, OMEGA, ETA = 0.5, 2.0, 0.01
C, R = np.array([0.0, -1.0]), 0.3


def flow(x, tau):
    tau = np.atleast_1d(tau)
    g = np.exp(-SIGMA * tau)
    c, s = np.cos(OMEGA * tau), np.sin(OMEGA * tau)
    return np.stack([g * (c * x[0] + s * x[1]), g * (-s * x[0] + c * x[1])], axis=-1)


def h(y):
    return np.linalg.norm(y - C, axis=-1) - R


def value(x):
    v_l = float(x @ x)
    t_end = max(0.0, math.log(v_l / ETA**2) / (2 * SIGMA))
    taus = np.linspace(0.0, t_end, 65)
    hs = h(flow(x, taus))
    k = int(np.argmin(hs))
    a, b = taus[max(k - 1, 0)], taus[min(k + 1, 64)]
    phi = (math.sqrt(5) - 1) / 2
    for _ in range(40):
        c1, c2 = b - phi * (b - a), a + phi * (b - a)
        if h(flow(x, c1))[0] < h(flow(x, c2))[0]:
            b = c2
        else:
            a = c1
    tau = 0.5 * (a + b)
    y = flow(x, tau)[0]
    g = (y - C) / np.linalg.norm(y - C)
    cs, sn, decay = math.cos(OMEGA * tau), math.sin(OMEGA * tau), math.exp(-SIGMA * tau)
    sens = decay * np.array([[cs, sn], [-sn, cs]])
    return float(h(y[None])[0]), sens.T @ g


states = [np.array([2.5 * math.cos(a), 2.5 * math.sin(a)]) for a in np.linspace(0, 2 * math.pi, 16, endpoint=False)]
for x in states:
    value(x)
n = 2000
start = time.perf_counter()
for i in range(n):
    value(states[i % 16])
per = (time.perf_counter() - start) / n
print(f"numpy {np.__version__}: closed-form V + grad V, {per * 1e6:.1f} us per evaluation")
