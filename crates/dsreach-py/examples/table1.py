"""Table I of the paper from Python: three filters on the spiral DS from one start, over an
obstacle the nominal trajectory grazes (Sec. "Minimum intervention versus local safeguards").

The setting is the one `cargo xtask reproduce-paper` uses (docs/paper/table1.md: chosen by a
grid search for the numbers nearest the paper's), so the numbers printed are those of
docs/paper/table1.json. Run: python examples/table1.py
"""

import numpy as np

import dsreach as ds

# docs/paper/table1.md: sigma, omega, x0 = (r0, 0), ball radius R whose surface is
# clearance * R from the point the nominal run reaches at the grazing time, on the outer side.
SETTING = dict(decay_rate=0.5, angular_rate=0.6, start_radius=0.75, obstacle_radius=0.075,
               clearance=0.1, grazing_time=0.4, safety_gain=0.25, eta=0.01, duration=25.0,
               intervention_threshold=2e-3)
RUN = dict(step=0.01, goal_tolerance=0.05, stall_speed=1e-2)
METRICS = ["intervention_rate", "total_effort", "peak_correction", "path_deviation", "min_h"]


def grazed_ball(spiral, x0, s):
    """The ball the nominal run from x0 grazes at s['grazing_time'] (outer side of the arc)."""
    p = spiral.flow(x0, s["grazing_time"])
    v = spiral.f(p)
    n = np.array([-v[1], v[0]]) / np.linalg.norm(v)
    if n @ p < 0:
        n = -n
    r = s["obstacle_radius"]
    return ds.Ball(p + n * (r * (1.0 + s["clearance"])), r)


def table1(s=SETTING):
    """The metrics of CBF-on-V (ours), CBF-on-h and modulation, keyed as table1.json."""
    spiral = ds.SpiralDs(s["decay_rate"], s["angular_rate"])
    x0 = np.array([s["start_radius"], 0.0])
    ball = grazed_ball(spiral, x0, s)
    run = dict(RUN, duration=s["duration"])
    nominal = ds.simulate(spiral, ds.Nominal(spiral, ball), x0, **run)
    filters = {
        "cbf_on_v": ds.CbfOnV(ds.ClosedFormValue(spiral, ball, eta=s["eta"]), value_gain=1.0),
        "cbf_on_h": ds.CbfOnH(spiral, ball, safety_gain=s["safety_gain"]),
        "modulation": ds.ModulationFilter(spiral, [ball], tail_effect="unmodulated"),
    }
    rows = {}
    for key, f in filters.items():
        trace = ds.simulate(spiral, f, x0, **run)
        m = ds.metrics(trace, nominal, intervention_threshold=s["intervention_threshold"])
        rows[key] = {k: m[k] for k in METRICS}
    return rows


def main():
    rows = table1()
    names = {"cbf_on_v": "CBF-on-V (ours)", "cbf_on_h": "CBF-on-h", "modulation": "modulation"}
    print("| Metric | " + " | ".join(names.values()) + " |")
    print("|---|---|---|---|")
    for k in METRICS:
        cells = ["0" if rows[f][k] == 0 else f"{rows[f][k]:.3f}" for f in names]
        print(f"| {k.replace('_', ' ')} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
