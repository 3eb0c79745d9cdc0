"""Bad input is a typed exception with the Rust message; NaN never crashes and never reads safe."""

import numpy as np
import pytest

import dsreach as ds


@pytest.fixture()
def spiral_value():
    return ds.ClosedFormValue(ds.SpiralDs(0.5, 2.0), ds.Ball([0.0, -1.2], 0.4))


def test_exception_hierarchy():
    for name in ["ModelError", "GeometryError", "ValueFunctionError", "FilterError",
                 "LearningError", "SimulationError", "DatasetError", "ShapeError", "DtypeError"]:
        assert issubclass(getattr(ds, name), ds.DsreachError)
    assert issubclass(ds.ShapeError, ValueError)
    assert issubclass(ds.DtypeError, TypeError)


@pytest.mark.parametrize("bad", [
    np.array([1 + 2j, 0j]),
    np.array(["a", "b"]),
    np.array([True, False]),
    np.array([object(), object()], dtype=object),
    "not an array",
])
def test_dtype_errors(spiral_value, bad):
    with pytest.raises(ds.DtypeError):
        spiral_value.evaluate(bad)


def test_integer_and_float32_arrays_are_cast(spiral_value):
    v_int = spiral_value.evaluate(np.array([2, 0]))[0]
    v_float = spiral_value.evaluate(np.array([2.0, 0.0], dtype=np.float32))[0]
    assert v_int == v_float == spiral_value.evaluate([2.0, 0.0])[0]
    # A non-contiguous view reads the right entries.
    x = np.array([[1.5, 9.0, 0.0], [0.0, 9.0, 1.5]])[:, ::2]
    np.testing.assert_array_equal(spiral_value.evaluate(x)[0],
                                  [spiral_value([1.5, 0.0]), spiral_value([0.0, 1.5])])


@pytest.mark.parametrize("shape", [(3,), (2, 3), (2, 2, 2), ()])
def test_shape_errors(spiral_value, shape):
    with pytest.raises(ds.ShapeError) as e:
        spiral_value.evaluate(np.zeros(shape))
    assert "must have shape (2,) or (n, 2)" in str(e.value)


def test_model_errors_carry_the_rust_message():
    with pytest.raises(ds.ModelError) as e:
        ds.LinearDs(np.eye(2), np.zeros(2))
    assert e.value.kind == "UnstableSystem"
    assert "not exponentially stable" in str(e.value)
    with pytest.raises(ds.ModelError):
        ds.SpiralDs(-1.0, 2.0)
    with pytest.raises(ds.ShapeError):
        ds.LinearDs(-np.eye(3), np.zeros(2))
    with pytest.raises(ds.ModelError):
        ds.LpvDs.from_json("{\"attractor\": [0, 0]}")
    # The lpvds reader is datasets' (a corrupt file is a DatasetError naming the format).
    with pytest.raises(ds.DatasetError) as e:
        ds.LpvDs.from_lpvds_json("not json")
    assert e.value.kind == "Corrupt"
    assert "lpvds JSON" in str(e.value)


def test_geometry_and_value_errors():
    with pytest.raises(ds.GeometryError) as e:
        ds.Ball([0.0, 0.0], -1.0)
    assert e.value.kind == "NotPositive"
    with pytest.raises(ds.GeometryError):
        ds.Ball([np.nan, 0.0], 1.0)
    spiral = ds.SpiralDs(0.5, 2.0)
    # Assumption 3: the obstacle over the attractor is refused.
    with pytest.raises(ds.ValueFunctionError) as e:
        ds.ClosedFormValue(spiral, ds.Ball([0.0, 0.0], 0.5))
    assert e.value.kind == "AttractorNotClear"
    with pytest.raises(ds.ValueFunctionError):
        ds.ClosedFormValue(ds.StableNode.from_json(
            (__import__("conftest").FIXTURES / "node_jshape.json").read_text()), ds.Ball([1.0, 0.0], 0.1))
    with pytest.raises(ds.ShapeError):
        ds.ClosedFormValue(spiral, ds.Ball([1.0, 0.0, 0.0], 0.1))
    with pytest.raises(ds.ValueFunctionError):
        ds.value(spiral, ds.Ball([1.0, 1.0], 0.1), [2.0, 0.0], method="bogus")


def test_nan_state_never_reads_safe(spiral_value):
    with pytest.raises(ds.ValueFunctionError) as e:
        spiral_value.evaluate([np.nan, 0.0])
    assert e.value.kind == "NotFinite"
    x = np.array([[1.5, 0.0], [np.nan, 0.0], [np.inf, 1.0], [0.0, 1.5]])
    with pytest.raises(ds.ValueFunctionError) as e:
        spiral_value.evaluate(x)
    assert "state 1" in str(e.value)
    v, g, t = spiral_value.evaluate(x, on_error="nan")
    assert np.isnan(v[1]) and np.isnan(v[2]) and np.isnan(g[1]).all()
    assert not (v[1] >= 0) and not (v[2] >= 0)
    assert np.isfinite(v[[0, 3]]).all()
    h, gh = ds.Ball([0.0, 0.0], 1.0).h([np.nan, 0.0])
    assert np.isnan(h) and not (h >= 0)
    assert np.isnan(ds.SpiralDs(0.5, 2.0).f([np.nan, 1.0])).all()


def test_nan_filter_tick_is_an_error(spiral_value):
    f = ds.CbfOnV(spiral_value)
    with pytest.raises(ds.FilterError) as e:
        f.filter([np.nan, 0.0])
    assert e.value.kind in ("NotFinite", "Value")
    with pytest.raises(ds.FilterError) as e:
        f.filter(np.array([[2.0, 0.0], [np.nan, 0.0]]))
    assert "tick 1" in str(e.value)
    lin = ds.LinearDs(-np.eye(2), np.zeros(2))
    b = ds.BarrierFilter([ds.ClosedFormValue(lin, ds.Ball([2.0, 0.0], 0.5))])
    with pytest.raises(ds.FilterError):
        b.filter([1e308, np.inf])


def test_bad_keywords():
    lin = ds.LinearDs(-np.eye(2), np.zeros(2))
    v = ds.ClosedFormValue(lin, ds.Ball([2.0, 0.0], 0.5))
    with pytest.raises(ds.FilterError):
        ds.BarrierFilter([v], recovery="sideways")
    with pytest.raises(ds.FilterError):
        ds.BarrierFilter([v], value_gain=-1.0)
    with pytest.raises(ds.FilterError):
        ds.BarrierFilter([])
    with pytest.raises(ds.FilterError):
        ds.ModulationFilter(lin, ds.Box([2.0, 0.0], [0.5, 0.5]))
    with pytest.raises(ds.ValueFunctionError):
        v.evaluate([1.0, 1.0], on_error="ignore")
    with pytest.raises(ds.ValueFunctionError):
        ds.value_grid(v, (0.0, 1.0), (0.0, 1.0), 1, 10)


def test_learning_refuses_nan_demonstrations():
    t = np.linspace(0.0, 5.0, 100)
    p = np.stack([np.exp(-t), np.exp(-t) * 0.5], axis=1)
    v = -p.copy()
    p_bad = p.copy()
    p_bad[10, 0] = np.nan
    with pytest.raises(ds.LearningError) as e:
        ds.fit_lpvds([p_bad], [v])
    assert e.value.kind == "NonFiniteSample"
    with pytest.raises(ds.ShapeError):
        ds.fit_lpvds([p], [v, v])


def test_missing_dataset_is_a_dataset_error(tmp_path):
    with pytest.raises(ds.DatasetError):
        ds.load_lasa("NoSuchShape", data_dir=str(tmp_path))
