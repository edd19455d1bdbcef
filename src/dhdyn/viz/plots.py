"""Plots of a simulated run (PNG): positions, rates, torques, tracking and RCM errors, energy.

Each plot is laid out with fixed margins (in inches, from the figure's size), drawn once on an
Agg canvas and written from that canvas as an RGB PNG; only when a label would not fit (long
tick labels) is the layout redone with ``tight_layout`` and drawn a second time. matplotlib is
imported with the first plot, without pyplot.
"""

from __future__ import annotations

from contextvars import ContextVar
from pathlib import Path

import numpy as np

from dhdyn.model.robot_model import UNITS
from dhdyn.text import plot_text
from dhdyn.viz.arm import new_figure

REFERENCE_STYLE = {"color": "black", "ls": "--", "lw": 1.2}
LIMIT_STYLE = {"color": "#9e9e9e", "ls": ":", "lw": 1.2}
DPI = 100
MARGINS = {"left": 0.95, "right": 0.2, "top": 0.5, "bottom": 0.5, "gap": 0.3}  # inches
PNG_COMPRESSION = 1  # zlib level: flat colours compress well even so, and 3x faster than 6
# while plot_run draws, the stacked plots share one figure: {dof: (figure, axes)}
_SHARED_STACKS: ContextVar[dict | None] = ContextVar("shared_stacks", default=None)


def _units(robot, quantity: str) -> list[str]:
    key = "effort" if quantity == "torque" else quantity
    return [UNITS[k][key] for k in robot.model.coordinate_kinds]


def _title(result, what: str) -> str:
    return f"{plot_text(result.model)}: {what}  (controller: {result.controller})"


def _figure(rows: int, height: float, **kwargs):
    """A figure 8 in wide with ``rows`` axes stacked in one column, sharing x."""
    fig = new_figure(figsize=(8, height), dpi=DPI)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False, **kwargs)[:, 0]
    return fig, axes


def _stack(result, height=1.9):
    """The figure of one axes per coordinate: new, or inside :func:`plot_run` the previous
    plot's emptied (its axes and ticks are most of the cost of a plot)."""
    shared = _SHARED_STACKS.get()
    if shared is None:
        return _figure(result.dof, 1.2 + height * result.dof)
    if result.dof not in shared:
        shared[result.dof] = _figure(result.dof, 1.2 + height * result.dof)
        return shared[result.dof]
    fig, axes = shared[result.dof]
    from matplotlib.ticker import ScalarFormatter

    for ax in axes:
        for artist in [*ax.lines, *ax.texts]:
            artist.remove()
        if ax.get_legend() is not None:
            ax.get_legend().remove()
        ax.set_prop_cycle(None)
        ax.yaxis.set_major_formatter(ScalarFormatter())
        ax.relim()
        ax.set_autoscale_on(True)
        ax.set_ylabel("")
    return fig, axes


def _fixed_layout(fig, rows: int) -> None:
    w, h = fig.get_size_inches()
    m = MARGINS
    axes_h = (h - m["top"] - m["bottom"] - (rows - 1) * m["gap"]) / rows
    fig.subplots_adjust(
        left=m["left"] / w,
        right=1 - m["right"] / w,
        top=1 - m["top"] / h,
        bottom=m["bottom"] / h,
        hspace=m["gap"] / axes_h,
    )


def _overflows(fig, axes, renderer) -> bool:
    """Whether a label, tick label or title of the drawn figure lies (partly) outside it."""
    box = fig.bbox
    texts = [fig._suptitle] if fig._suptitle is not None else []
    for ax in axes:
        texts += [ax.yaxis.label, ax.xaxis.label, ax.yaxis.offsetText, ax.title]
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            ticks = axis.get_major_ticks(len(axis.get_majorticklocs()))
            texts += [t.label1 for t in ticks if lo <= t.get_loc() <= hi]  # the drawn ones
    for text in texts:
        if not text.get_visible() or not text.get_text():
            continue
        ext = text.get_window_extent(renderer)
        if ext.x0 < box.x0 or ext.y0 < box.y0 or ext.x1 > box.x1 or ext.y1 > box.y1:
            return True
    return False


def _finish(fig, axes, path) -> Path:
    """Grid, x label, layout; one draw; the canvas written as an RGB PNG."""
    from PIL import Image

    axes[-1].set_xlabel("time t (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    _fixed_layout(fig, len(axes))
    canvas = fig.canvas
    canvas.draw()
    if _overflows(fig, axes, canvas.get_renderer()):
        fig.tight_layout()
        canvas.draw()
    rgb = np.asarray(canvas.buffer_rgba())[..., :3]
    Image.fromarray(rgb).save(path, format="PNG", dpi=(DPI, DPI), compress_level=PNG_COMPRESSION)
    return Path(path)


def _limits(robot, name: str):
    return robot.model.limits.get(name)


def _limit_lines(ax, values, label: str) -> None:
    """Dotted lines at limits that lie in view; the legend says when they are off scale.

    The axis is never stretched to a limit far from the data (it would flatten the curves).
    """
    lo, hi = ax.get_ylim()
    shown = [v for v in values if lo <= v <= hi]
    for v in shown:
        ax.axhline(v, **LIMIT_STYLE)
    ax.plot([], [], **LIMIT_STYLE, label=label if shown else f"{label} (off scale)")
    ax.set_ylim(lo, hi)


def plot_positions(result, robot, path) -> Path:
    """Coordinates q(t) with the reference and the position limits."""
    fig, axes = _stack(result)
    for k, (ax, c, unit) in enumerate(
        zip(axes, result.coordinates, _units(robot, "position"), strict=True)
    ):
        ax.plot(result.t, result.q[:, k], lw=1.8, label=f"{c} (simulated)")
        if result.q_ref is not None:
            ax.plot(result.t, result.q_ref[:, k], **REFERENCE_STYLE, label=f"{c} (reference)")
        spec = _limits(robot, c)
        if spec is not None and spec.lower is not None:
            _limit_lines(
                ax,
                (spec.lower, spec.upper),
                f"position limits [{spec.lower:g}, {spec.upper:g}] {unit}",
            )
        ax.set_ylabel(f"{c} ({unit})")
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(_title(result, "joint positions"))
    return _finish(fig, axes, path)


def plot_velocities(result, robot, path) -> Path:
    """Rates qd(t) with the reference rates."""
    fig, axes = _stack(result)
    for k, (ax, c, unit) in enumerate(
        zip(axes, result.coordinates, _units(robot, "velocity"), strict=True)
    ):
        ax.plot(result.t, result.qd[:, k], lw=1.8, color="C1", label=f"d({c})/dt (simulated)")
        if result.qd_ref is not None:
            ax.plot(
                result.t, result.qd_ref[:, k], **REFERENCE_STYLE, label=f"d({c})/dt (reference)"
            )
        ax.set_ylabel(f"d({c})/dt ({unit})")
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(_title(result, "joint velocities"))
    return _finish(fig, axes, path)


def plot_torques(result, robot, path) -> Path:
    """Generalized forces tau(t) (after saturation) with the effort limits."""
    fig, axes = _stack(result)
    for k, (ax, c, unit) in enumerate(
        zip(axes, result.coordinates, _units(robot, "torque"), strict=True)
    ):
        ax.plot(result.t, result.tau[:, k], lw=1.8, color="C2", label=f"tau {c}")
        spec = _limits(robot, c)
        if spec is not None and spec.effort is not None:
            _limit_lines(ax, (-spec.effort, spec.effort), f"effort limit +-{spec.effort:g} {unit}")
        ax.set_ylabel(f"tau {c} ({unit})")
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(_title(result, "generalized forces"))
    return _finish(fig, axes, path)


def plot_tracking_error(result, robot, path) -> Path:
    """Tracking error q_ref - q per coordinate."""
    if result.q_ref is None:
        raise ValueError("the run has no reference, so no tracking error to plot")
    fig, axes = _stack(result)
    err = result.tracking_error
    for k, (ax, c, unit) in enumerate(
        zip(axes, result.coordinates, _units(robot, "position"), strict=True)
    ):
        ax.plot(result.t, err[:, k], lw=1.8, color="C3", label=f"{c}_ref - {c}")
        ax.axhline(0.0, color="black", lw=0.6)
        ax.set_ylabel(f"error ({unit})")
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(_title(result, "tracking error"))
    return _finish(fig, axes, path)


def plot_rcm_error(result, robot, path) -> Path:
    """Distance of the tool axis from the RCM point over time (log scale)."""
    if result.rcm_error is None:
        raise ValueError(f"{result.model} has no remote centre of motion, so no RCM error to plot")
    fig, (ax,) = _figure(1, 3.6)
    floor = 1e-18  # exact zeros have no logarithm
    ax.semilogy(
        result.t,
        np.maximum(result.rcm_error, floor),
        lw=1.8,
        color="C4",
        label="distance of the tool axis from the RCM point",
    )
    ax.axhline(np.finfo(float).eps, **LIMIT_STYLE, label="machine epsilon (2.2e-16)")
    ax.set_ylabel("RCM error (m)")
    ax.set_ylim(floor, max(1e-12, 10 * float(np.nanmax(result.rcm_error, initial=floor))))
    ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(_title(result, "remote centre of motion error"))
    return _finish(fig, [ax], path)


def plot_energy(result, robot, path) -> Path:
    """Kinetic, potential and total energy with the work of tau (less the work against
    friction, for robots with drives), and the balance E - E0 - W (+ D)."""
    fig, (ax, bx) = _figure(2, 6.2, gridspec_kw={"height_ratios": [2, 1]})
    e0 = result.energy[0] if len(result.t) else 0.0
    ax.plot(result.t, result.kinetic, lw=1.6, label="kinetic T")
    ax.plot(result.t, result.potential, lw=1.6, label="potential U")
    ax.plot(result.t, result.energy, lw=2.2, color="black", label="total E = T + U")
    if result.dissipated is None:
        ax.plot(result.t, e0 + result.work, lw=1.6, ls="--", color="C3", label="E(0) + work of tau")
        balance = "E - E(0) - W (J)"
    else:  # drives: the work done against friction leaves the system
        ax.plot(
            result.t,
            e0 + result.work - result.dissipated,
            lw=1.6,
            ls="--",
            color="C3",
            label="E(0) + work of tau - work against friction",
        )
        balance = "E - E(0) - W + D (J)"
    ax.set_ylabel("energy (J)")
    ax.legend(loc="best", fontsize=8)
    bx.plot(result.t, result.energy_balance_error, lw=1.6, color="C3")
    bx.axhline(0.0, color="black", lw=0.6)
    bx.set_ylabel(balance)
    bx.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    fig.suptitle(_title(result, "energy balance"))
    return _finish(fig, [ax, bx], path)


def plot_run(result, robot, directory) -> list[Path]:
    """Every plot that applies to the run, as PNGs in ``directory``; returns their paths."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    token = _SHARED_STACKS.set({})
    try:
        return _plot_run(result, robot, directory)
    finally:
        _SHARED_STACKS.reset(token)


def _plot_run(result, robot, directory: Path) -> list[Path]:
    out = [
        plot_positions(result, robot, directory / "positions.png"),
        plot_velocities(result, robot, directory / "velocities.png"),
        plot_torques(result, robot, directory / "torques.png"),
    ]
    if result.q_ref is not None:
        out.append(plot_tracking_error(result, robot, directory / "tracking_error.png"))
    if result.rcm_error is not None:
        out.append(plot_rcm_error(result, robot, directory / "rcm_error.png"))
    out.append(plot_energy(result, robot, directory / "energy.png"))
    return out
