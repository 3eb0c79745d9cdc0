"""Shared paths and data for the dsreach pytest suite."""

import json
import os
import pathlib

import pytest

CRATE = pathlib.Path(__file__).resolve().parents[2]
ROOT = CRATE.parents[1]
FIXTURES = ROOT / "fixtures" / "models"


@pytest.fixture(scope="session")
def reference():
    """The Rust results of tests/it (tests/reference.json)."""
    return json.loads((CRATE / "tests" / "reference.json").read_text())


@pytest.fixture(scope="session")
def fixture_text():
    return lambda name: (FIXTURES / name).read_text()


def data_dir():
    """$DSREACH_DATA_DIR, else <workspace>/../shared/data (the README's layout)."""
    return pathlib.Path(os.environ.get("DSREACH_DATA_DIR", ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def lasa_dir():
    """The data folder holding lasa/JShape.mat; skips without it unless DSREACH_REQUIRE_DATA=1."""
    d = data_dir()
    if not (d / "lasa" / "JShape.mat").is_file():
        if os.environ.get("DSREACH_REQUIRE_DATA") == "1":
            pytest.fail(f"LASA JShape missing under {d} and DSREACH_REQUIRE_DATA=1")
        pytest.skip(f"LASA data not found under {d} (set DSREACH_DATA_DIR)")
    return d
