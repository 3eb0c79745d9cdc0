"""The GIL is released while Rust works: another Python thread runs during a long call."""

import threading
import time

import numpy as np

import dsreach as ds


def test_python_runs_in_another_thread_during_a_batch():
    value = ds.ClosedFormValue(ds.SpiralDs(0.5, 2.0), ds.Ball([0.0, -1.2], 0.4))
    x = np.random.default_rng(0).uniform(-2.0, 2.0, (200_000, 2))
    span = {}

    def work():
        span["start"] = time.perf_counter()
        value.evaluate(x, on_error="nan")
        span["end"] = time.perf_counter()

    worker = threading.Thread(target=work)
    stamps = []
    worker.start()
    while worker.is_alive():
        stamps.append(time.perf_counter())
    worker.join()
    inside = [t for t in stamps if span["start"] < t < span["end"]]
    # With the GIL held through the call, this thread could only run before the call entered
    # Rust (at most one switch interval, 5 ms) and after it returned; released, it runs
    # throughout. The call takes far longer than a switch interval.
    duration = span["end"] - span["start"]
    assert duration > 20 * 0.005, duration
    assert inside and inside[-1] - inside[0] > 0.5 * duration, (duration, len(inside))
