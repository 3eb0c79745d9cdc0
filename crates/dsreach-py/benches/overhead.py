"""The Python side of the overhead benchmark: V + grad V through `dsreach` per call and per
batch of 10,000 states, on the states of benches/overhead.rs (a 100 x 100 grid over [-2, 2]^2),
the spiral (sigma 0.5, omega 2) around the ball (0, -1.2), r 0.4, closed form.

Run after `maturin develop --release`: python benches/overhead.py
Compare with `cargo bench -p dsreach-py --bench overhead`.
"""

import statistics
import time

import numpy as np

import dsreach as ds


def best_of(f, repeats, number):
    """Median over `repeats` of the mean time of `number` calls (s)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(number):
            f()
        times.append((time.perf_counter() - start) / number)
    return statistics.median(times)


def main():
    value = ds.ClosedFormValue(ds.SpiralDs(0.5, 2.0), ds.Ball([0.0, -1.2], 0.4))
    axis = np.linspace(-2.0, 2.0, 100)
    xs = np.array([[a, b] for a in axis for b in axis])
    # The same numbers as one Rust evaluation per state.
    v, g, _ = value.evaluate(xs, on_error="nan")
    assert np.isfinite(v).all()

    rows = list(xs)
    it = iter(range(10**9))

    def one():
        return value.evaluate(rows[next(it) % len(rows)])

    per_call = best_of(one, 7, 2000)
    batch = best_of(lambda: value.evaluate(xs, on_error="nan"), 7, 3)
    print(f"python per call (one state, np.ndarray (2,)): {per_call * 1e6:.2f} us")
    print(f"python batch of 10000: {batch * 1e3:.2f} ms ({batch / len(xs) * 1e6:.3f} us per state)")


if __name__ == "__main__":
    main()
