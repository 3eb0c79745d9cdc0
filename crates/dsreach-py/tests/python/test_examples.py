"""The example scripts: Table I from Python equals the committed docs/paper/table1.json (made by
`cargo xtask reproduce-paper` in Rust), and the LASA example runs."""

import importlib.util
import json
import os
import subprocess
import sys

import pytest

from conftest import CRATE, ROOT


def load(name):
    spec = importlib.util.spec_from_file_location(name, CRATE / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_table1_from_python_equals_the_rust_table():
    rows = load("table1").table1()
    expected = json.loads((ROOT / "docs" / "paper" / "table1.json").read_text())
    assert set(rows) == set(expected)
    for f, metrics in expected.items():
        for k, v in metrics.items():
            # table1.json rounds to 9 decimals.
            assert rows[f][k] == pytest.approx(v, abs=1e-9), (f, k)
    assert rows["cbf_on_v"]["intervention_rate"] == 0.0


def test_lasa_example_fits_certifies_and_plots(lasa_dir, tmp_path):
    out = tmp_path / "v.png"
    env = dict(os.environ, DSREACH_DATA_DIR=str(lasa_dir))
    r = subprocess.run([sys.executable, str(CRATE / "examples" / "lasa_lpvds.py"), "JShape",
                        "--out", str(out), "--nodes", "12"], env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    assert "certified alpha_L" in r.stdout
    try:
        import matplotlib  # noqa: F401
        assert out.is_file() and out.stat().st_size > 1000
    except ImportError:
        assert "no plot" in r.stdout


def test_fit_lpvds_on_jshape_gives_the_committed_model(lasa_dir, fixture_text):
    import dsreach as ds
    shape = ds.load_lasa("JShape", data_dir=str(lasa_dir))
    assert len(shape["demonstrations"]) == 7
    d0 = shape["demonstrations"][0]
    assert d0["positions"].shape[1] == 2 and d0["positions"].shape == d0["velocities"].shape
    lpv = ds.fit_lpvds([d["positions"] for d in shape["demonstrations"]],
                       [d["velocities"] for d in shape["demonstrations"]])
    assert lpv.decay_rate > 0
    assert json.loads(lpv.to_json()) == json.loads(fixture_text("lpvds_jshape.json"))
