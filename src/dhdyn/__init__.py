"""dhdyn: kinematics and dynamics of Denavit-Hartenberg robot arms, symbolic and numeric.

The contract between description and computation (as MuJoCo's "mjModel is constant, mjData is
scratch"): a robot *file* (TOML, possibly symbolic, possibly with coupled joints) is read and
checked once into an immutable :class:`~dhdyn.model.RobotModel`. Algorithms -- kinematics,
the Newton-Euler recursion, the B / C / g partition, code generation, simulation -- are free
functions of that model and a state; they never change the model and keep no hidden state
between calls. :class:`Robot` bundles a model with those algorithms as methods.

Every recursion is written once, against a small table of operations (:mod:`dhdyn.ops`), and
runs both on sympy expressions and on batched NumPy arrays.

>>> import dhdyn
>>> robot = dhdyn.load("davinci-xi")
>>> robot.coordinates, robot.dof
(('theta1', 'theta2', 'd5'), 3)
"""

from pathlib import Path

from dhdyn.errors import (
    CompilerError,
    DhdynError,
    RobotFileError,
    RobotFileWarning,
    RunFileWarning,
    SimulationError,
)
from dhdyn.io.robot_file_read import shipped_models
from dhdyn.kinematics.ik import IKStatus
from dhdyn.lazy import lazy_module
from dhdyn.robot import BaseMotion, Robot, load
from dhdyn.version import __version__

# what `import dhdyn` does not load (ARCHITECTURE.md, "Imports"):
_simulation = lazy_module("dhdyn.simulation")  # start-up: SciPy's integrators
_identification = lazy_module("dhdyn.identification")  # start-up: SciPy, the readers, the fits
_casadi_functions = lazy_module("dhdyn.casadi_functions")  # start-up: the programs; CasADi
_jax_functions = lazy_module("dhdyn.jax_functions")  # start-up: the programs; JAX
_urdf_write = lazy_module("dhdyn.io.urdf_write")  # start-up: the URDF writer and its XML


def compile(robot: Robot, **kwargs):  # noqa: A001 - the public name of DESIGN.md
    """Generate, build and cache C for ``robot``: an object with the same numeric methods.

    After it, ``robot``'s own dynamics methods use the build too (with ``functions=`` that add
    the derivatives, its derivative methods and ``linearize`` without a base motion and with
    sign Coulomb friction; docs/derivatives.md), and so does every robot of the same model in
    later processes (the cache is on disk).
    See :func:`dhdyn.codegen.compiled.compile_robot` for the options.
    """
    if not isinstance(robot, Robot):
        raise ValueError(f"dhdyn.compile takes a dhdyn.Robot, got {type(robot).__name__}")
    return robot.compile(**kwargs)


def simulate(robot: Robot, t_final: float, controller=None, **kwargs):
    """Integrate the forward dynamics; see :func:`dhdyn.simulation.simulate`."""
    return _simulation.simulate(robot, t_final, controller=controller, **kwargs)


def identify(robot: Robot, runs, method: str | None = None, prior=None, **kwargs):
    """Fit the base parameters to measured runs; see :func:`dhdyn.identification.identify`
    (``method`` None: its default, ``"wls"``, the one of the CLI)."""
    if method is not None:
        kwargs["method"] = method
    return _identification.identify(robot, runs, prior=prior, **kwargs)


def load_run(path, robot: Robot, layout=None):
    """Read a measured run (CSV, NPZ, a layout, a ROS bag) in the robot's coordinates; see
    :func:`dhdyn.identification.load_run`."""
    return _identification.load_run(path, robot, layout=layout)


def excitation(robot: Robot, **kwargs):
    """An optimised excitation trajectory; see :func:`dhdyn.identification.excitation`."""
    return _identification.excitation(robot, **kwargs)


def export_urdf(robot: Robot, path):
    """Write ``robot`` as a URDF file (coupled rows as ``<mimic>`` joints, unique names), as
    ``dhdyn export-urdf`` does.

    Parameters
    ----------
    robot : Robot
    path : str or Path
        The file to write (its folder is made if needed).

    Returns
    -------
    dhdyn.io.urdf_write.Urdf
        The document: its ``text``, which URDF joint carries each coordinate
        (``coordinate_joints``), the ``mimics``, and the ``notes`` on defaults written where the
        robot file gives none (effort and velocity limits).
    """
    if not isinstance(robot, Robot):
        raise ValueError(f"dhdyn.export_urdf takes a dhdyn.Robot, got {type(robot).__name__}")
    doc = _urdf_write.urdf_from_robot(robot)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc.write(path)
    return doc


def casadi(robot: Robot):
    """The model as ``casadi.Function`` s; see :func:`dhdyn.casadi_functions.casadi_functions`."""
    if not isinstance(robot, Robot):
        raise ValueError(f"dhdyn.casadi takes a dhdyn.Robot, got {type(robot).__name__}")
    return _casadi_functions.casadi_functions(robot)


def jax(robot: Robot):
    """The model as jitted JAX functions; see :func:`dhdyn.jax_functions.jax_functions`."""
    if not isinstance(robot, Robot):
        raise ValueError(f"dhdyn.jax takes a dhdyn.Robot, got {type(robot).__name__}")
    return _jax_functions.jax_functions(robot)


__all__ = [
    "__version__",
    "BaseMotion",
    "CompilerError",
    "DhdynError",
    "IKStatus",
    "Robot",
    "RobotFileError",
    "RobotFileWarning",
    "RunFileWarning",
    "SimulationError",
    "casadi",
    "compile",
    "excitation",
    "export_urdf",
    "identify",
    "jax",
    "load",
    "load_run",
    "shipped_models",
    "simulate",
]
