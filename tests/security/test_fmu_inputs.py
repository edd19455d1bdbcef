"""The FMU's numeric input (issue 9, class 8): a NaN input is reported as a NaN input, not as a
singular mass matrix; a communication step too long for max_step substeps is an error, not one
giant Runge-Kutta step."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import dhdyn

fmpy = pytest.importorskip("fmpy")
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")

from ctypes import byref  # noqa: E402

from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (  # noqa: E402
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy  # noqa: E402


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    from dhdyn.codegen.fmu import export_fmu

    path = tmp_path_factory.mktemp("fmu") / "polar.fmu"
    export_fmu(dhdyn.load("polar"), path, binary="build")
    unzipped = fmpy.extract(str(path))
    md = fmpy.read_model_description(str(path))
    yield md, unzipped
    shutil.rmtree(unzipped, ignore_errors=True)


@pytest.fixture
def slave(fmu):
    md, unzipped = fmu
    messages: list[str] = []

    def logger(_env, _name, _status, _category, message):
        messages.append(message.decode())

    instance = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzipped,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="probe",
    )
    # as fmpy.simulate_fmu does for a logger: a proxy formats the FMU's printf-style message
    from ctypes import CDLL, util

    libc = CDLL(util.find_library("c"))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)
    addLoggerProxy(byref(callbacks))
    instance.instantiate(loggingOn=True, callbacks=callbacks)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    instance.setupExperiment(startTime=0.0)
    instance.enterInitializationMode()
    instance.exitInitializationMode()
    yield instance, vr, messages
    instance.terminate()
    instance.freeInstance()


def test_nan_input_is_reported_as_nan(slave):
    instance, vr, messages = slave
    with pytest.raises(FMICallException, match="fmi2SetReal"):
        instance.setReal([vr["tau_theta1"]], [float("nan")])
    assert "fmi2SetReal: tau_theta1 = nan is not a finite number" in messages
    instance.setReal([vr["tau_theta1"]], [0.5])  # the FMU still works
    instance.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    assert np.isfinite(instance.getReal([vr["q_theta1"]])[0])


def test_infinite_parameter_and_max_step_are_refused(slave):
    instance, vr, messages = slave
    with pytest.raises(FMICallException):
        instance.setReal([vr["m2"]], [float("inf")])
    with pytest.raises(FMICallException):
        instance.setReal([vr["max_step"]], [0.0])
    log = "\n".join(messages)
    assert "m2 = inf is not a finite number" in log
    assert "max_step must be positive" in log


def test_absurd_communication_step_is_an_error(slave):
    instance, vr, messages = slave
    before = instance.getReal([vr["q_theta1"]])
    with pytest.raises(FMICallException, match="fmi2DoStep"):
        instance.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e17)
    log = "\n".join(messages)
    assert "a step of 1e+17 s needs 1e+20 Runge-Kutta substeps of max_step = 0.001 s" in log
    assert "more than 1e7" in log
    assert instance.getReal([vr["q_theta1"]]) == before  # nothing was integrated
    with pytest.raises(FMICallException, match="fmi2DoStep"):
        instance.doStep(currentCommunicationPoint=0.0, communicationStepSize=float("nan"))
    assert "the step size must be a finite number >= 0, not nan" in messages[-1]


def test_a_long_but_feasible_step_is_split_into_substeps(slave):
    instance, vr, _ = slave
    instance.doStep(currentCommunicationPoint=0.0, communicationStepSize=2.0)  # 2000 substeps
    assert np.all(np.isfinite(instance.getReal([vr["q_theta1"], vr["q_d2"]])))
