"""Fit a certified LPV-DS on a LASA shape, certify it against an obstacle with the
reachability value function, and plot V (paper, Sec. "LPV-DS" and Fig. main).

Needs the LASA data (DSREACH_DATA_DIR=<folder with lasa/JShape.mat>, or a first-use download).
Run: python examples/lasa_lpvds.py [Shape] [--out v.png]
"""

import argparse
import time

import numpy as np

import dsreach as ds


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("shape", nargs="?", default="JShape")
    parser.add_argument("--out", default="lasa_value.png")
    parser.add_argument("--nodes", type=int, default=60, help="grid nodes per axis")
    args = parser.parse_args()

    shape = ds.load_lasa(args.shape)
    demos = shape["demonstrations"]
    print(f"{shape['name']}: {len(demos)} demonstrations from {shape['path']}")
    start = time.perf_counter()
    lpv = ds.fit_lpvds([d["positions"] for d in demos], [d["velocities"] for d in demos])
    print(f"fitted K = {lpv.components} in {time.perf_counter() - start:.1f} s, "
          f"certified alpha_L = {lpv.decay_rate:.4f} 1/s")

    # An obstacle on the middle of the demonstrated path, clear of the attractor (Assumption 3).
    path = demos[0]["positions"]
    centre = path[len(path) // 3]
    span = np.ptp(np.concatenate([d["positions"] for d in demos]), axis=0).max()
    ball = ds.Ball(centre, 0.05 * span)
    value = ds.RolloutValue(lpv, ball, eta=0.02 * span)
    starts = np.array([d["positions"][0] for d in demos])
    v, g, tau = value.evaluate(starts)
    for i, (vi, ti) in enumerate(zip(v, tau)):
        verdict = "certified safe" if vi >= 0 else "unsafe: the nominal rollout enters the obstacle"
        print(f"demo {i}: V(x0) = {vi:+.4f} m, tau* = {ti:.2f} s, {verdict}")

    lo = np.concatenate([d["positions"] for d in demos]).min(axis=0) - 0.1 * span
    hi = np.concatenate([d["positions"] for d in demos]).max(axis=0) + 0.1 * span
    start = time.perf_counter()
    xs, ys, vg = ds.value_grid(value, (lo[0], hi[0]), (lo[1], hi[1]), args.nodes, args.nodes)
    print(f"V on {args.nodes} x {args.nodes} nodes in {time.perf_counter() - start:.1f} s; "
          f"safe fraction {np.mean(vg >= 0):.2f}, {np.isnan(vg).sum()} nodes not certified")

    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot")
        return
    fig, ax = plt.subplots(figsize=(6, 5))
    m = ax.pcolormesh(xs, ys, vg, cmap="RdBu", shading="auto",
                      vmin=-np.nanmax(abs(vg)), vmax=np.nanmax(abs(vg)))
    ax.contour(xs, ys, vg, levels=[0.0], colors="k", linewidths=1.5)
    for d in demos:
        ax.plot(d["positions"][:, 0], d["positions"][:, 1], "k-", lw=0.6, alpha=0.6)
    t = np.linspace(0, 2 * np.pi, 100)
    ax.plot(centre[0] + 0.05 * span * np.cos(t), centre[1] + 0.05 * span * np.sin(t), "k", lw=2)
    ax.plot(0, 0, "k*", ms=12)
    fig.colorbar(m, label="V (m)")
    ax.set_title(f"LPV-DS on {shape['name']}: V(x), zero level in black")
    ax.set_aspect("equal")
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
