"""Derivations shared by the report tests (each derived once per session: a few seconds)."""

from __future__ import annotations

import pytest

import dhdyn
from dhdyn.report import derive


@pytest.fixture(scope="session")
def polar_derivation():
    return derive(dhdyn.load("polar").model, constants="symbolic", steps=True)


@pytest.fixture(scope="session")
def planar_derivation():
    return derive(dhdyn.load("planar-2r").model, constants="symbolic")
