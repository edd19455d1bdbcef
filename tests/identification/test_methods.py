"""The registry of identification methods: the API, the Dask path and the CLI read one table,
and a method added to it is offered and run everywhere without another file changing."""

from __future__ import annotations

import inspect

import numpy as np
import pytest
from identification_support import simulated_run, trajectory

import dhdyn
from dhdyn.cli.identify import register
from dhdyn.identification import fit as fit_module
from dhdyn.identification import methods
from dhdyn.identification.distributed import identify_dask


def _parser():
    import argparse

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    return parser


def _method_action(parser):
    sub = next(a for a in parser._actions if a.dest and a.choices and "identify" in a.choices)
    identify = sub.choices["identify"]
    return next(a for a in identify._actions if a.dest == "method")


def test_one_default_in_the_api_the_dask_path_and_the_cli():
    action = _method_action(_parser())
    assert action.default == methods.DEFAULT_METHOD
    assert tuple(action.choices) == tuple(methods.METHODS)
    for name, m in methods.METHODS.items():
        assert m.summary in action.help, name
    for function in (fit_module.identify, identify_dask):
        assert inspect.signature(function).parameters["method"].default == methods.DEFAULT_METHOD
    # dhdyn.identify passes no method of its own: the library's default decides
    assert inspect.signature(dhdyn.identify).parameters["method"].default is None


def test_an_unknown_method_names_the_choices():
    robot = dhdyn.load("planar-2r")
    run, _ = simulated_run(robot, trajectory(robot, 1), 200)
    with pytest.raises(ValueError, match="method must be one of ols, wls, consistent; got 'lsq'"):
        dhdyn.identify(robot, run, method="lsq")


def test_dhdyn_identify_defaults_to_the_registry_default():
    """dhdyn.identify without a method fits as DEFAULT_METHOD ('wls'), which differs from
    OLS where the coordinates' noise differs."""
    robot = dhdyn.load("planar-2r")
    noise = np.array([0.02, 0.2])  # unequal noise: weighting changes the estimate
    run, _ = simulated_run(robot, trajectory(robot, 2), 600, noise=noise)
    fit = dhdyn.identify(robot, run)
    assert fit.method == methods.DEFAULT_METHOD == "wls"
    wls = dhdyn.identify(robot, run, method="wls").values
    ols = dhdyn.identify(robot, run, method="ols").values
    np.testing.assert_array_equal(fit.values, wls)
    assert not np.allclose(wls, ols, rtol=1e-6)


def test_a_registered_method_is_offered_and_run_everywhere(monkeypatch):
    """A new row of METHODS (ordinary least squares, then the consistent fit) is accepted by
    dhdyn.identify and offered by `dhdyn identify --method` with no other change."""
    new = methods.Method("ols-consistent", "ols", True, "ordinary least squares, then consistent")
    monkeypatch.setitem(methods.METHODS, new.name, new)
    action = _method_action(_parser())
    assert "ols-consistent" in action.choices and new.summary in action.help
    robot = dhdyn.load("planar-2r")
    run, _ = simulated_run(robot, trajectory(robot, 3), 400)
    fit = dhdyn.identify(robot, run, method="ols-consistent")
    assert fit.method == "ols-consistent" and fit.consistent
    assert fit.info["bounds"] is not None or robot.model.identification_bounds is None
