"""Shared fixtures: the shipped models, a seeded random generator, the hypothesis CI profile."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

import dhdyn

# A plain robot's methods choose their path on first use (dhdyn.codegen.choice: a cached build,
# else a background build). The suite runs on the NumPy path unless $DHDYN_BACKEND says
# otherwise, for time, not for correctness: a background build per model and test process
# (seconds of sympy and a compiler each, on the 2-core CI machine) would make the suite minutes
# slower and its timing depend on when builds land. Under DHDYN_BACKEND=auto the oracle and
# dynamics tests pass as well (tests/oracles and tests/dynamics, 382 tests, with the builds
# landing mid-run). The chooser's own tests set auto themselves (tests/test_fast_calls.py,
# tests/security/).
os.environ.setdefault("DHDYN_BACKEND", "numpy")

# A seeded, bounded profile: CI runs are reproducible and keep to the time budget.
settings.register_profile(
    "ci",
    max_examples=40,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", max_examples=100, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

SHIPPED = dhdyn.shipped_models()


def pytest_addoption(parser):
    parser.addoption(
        "--update-golden",
        action="store_true",
        default=False,
        help="rewrite the golden files of the code generators instead of comparing with them",
    )


@pytest.fixture
def update_golden(request) -> bool:
    return bool(request.config.getoption("--update-golden"))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20231506)


@pytest.fixture(params=SHIPPED)
def shipped_robot(request) -> dhdyn.Robot:
    return dhdyn.load(request.param)
