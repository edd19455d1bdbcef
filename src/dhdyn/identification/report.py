"""The identification report: Markdown with tables, and PNG plots of the torques.

``identification.md`` holds the data used, the condition number, the base parameters with
their standard deviations (and the file's values, for comparison), the noise estimate per
coordinate, the physical checks and, with a validation run, the torque errors per coordinate;
``validation.png`` draws measured against predicted torque per coordinate, ``parameters.png``
the relative standard deviations; ``identification.json`` holds the same numbers for programs
(:func:`write_json`). The validation run is processed exactly as the fit's runs were. Names
from the robot file are escaped for Markdown.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dhdyn.model.robot_model import UNITS  # noqa: E402
from dhdyn.text import markdown_text  # noqa: E402

DPI = 110


def md(text) -> str:
    """Free text of the robot file as inert Markdown, one line (table cells included)."""
    return markdown_text(text)


def plain(text) -> str:
    """Free text for a plot label: matplotlib reads ``$...$`` as math, so ``$`` is escaped."""
    return str(text).replace("$", r"\$")


def validation_errors(fit, run) -> dict:
    """Measured vs predicted torque on a run processed exactly as the fit's runs were.

    The run is read with the fit's layout, filtered with its cutoff and order, differentiated
    the same way, its efforts paired with the state the fit's effort lag earlier
    (:meth:`Fit.prepare`) and trimmed by the same number of samples at both ends;
    every sample counts (near-zero velocities included: the error of the prediction a user
    would make).

    Returns
    -------
    dict
        ``name``; ``t`` (T,), ``measured``, ``predicted`` (T, dof); per coordinate ``rms``
        (dof,) in N m or N, ``relative`` (dof,) = ||tau - tau_pred|| / ||tau|| (the per-joint
        relative error of the literature, WPI's), ``sigma`` (dof,) the fit's noise estimate and
        ``noise_ratio`` = rms / sigma; ``actuators`` (names) and ``relative_actuators`` (the
        same relative error of the actuator efforts A^T tau) where the robot has a
        ``[transmission]``, else ``None``.
    """
    r = fit.prepare(run)
    trim = fit.processing.trim if fit.processing is not None else 0
    if trim and 2 * trim < len(r):
        sl = slice(trim, len(r) - trim)
        r = dataclasses.replace(r, t=r.t[sl], q=r.q[sl], tau=r.tau[sl], qd=r.qd[sl], qdd=r.qdd[sl])
    predicted = fit.predict((r.q, r.qd, r.qdd))
    err = predicted - r.tau

    def relative(measured, error):
        scale = np.linalg.norm(measured, axis=0)
        return np.linalg.norm(error, axis=0) / np.where(scale > 0, scale, 1.0)

    rms = np.sqrt(np.mean(err**2, axis=0))
    sigma = np.asarray(fit.sigma, dtype=float)
    out = {
        "name": r.name,
        "t": r.t,
        "measured": r.tau,
        "predicted": predicted,
        "rms": rms,
        "relative": relative(r.tau, err),
        "sigma": sigma,
        "noise_ratio": rms / np.where(sigma > 0, sigma, np.nan),
        "actuators": None,
        "relative_actuators": None,
    }
    spec = fit.source.model.drives
    if spec is not None and spec.has_transmission:
        A = np.array(
            spec.coordinates_from_actuators.xreplace(fit.source.model.constant_values), dtype=float
        )
        out["actuators"] = tuple(spec.actuators)
        out["relative_actuators"] = relative(r.tau @ A, err @ A)
    return out


# A base parameter whose std exceeds this fraction of its value is poorly determined.
POORLY_DETERMINED = 1.0
# Validation RMS error / noise estimate above which a coordinate is not at its noise floor.
NOISE_FLOOR_RATIO = 1.5


def poorly_determined(fit) -> list[str]:
    """The base parameters whose standard deviation exceeds their value."""
    return [
        n
        for n, v, s in zip(fit.names, fit.values, fit.std, strict=True)
        if s > POORLY_DETERMINED * abs(v)
    ]


def bounds_summary(fit, short: bool = False) -> str:
    """One line: the plausibility bounds of a consistent fit, where they come from, and
    whether the result keeps them (checked from its parameters); "none" without bounds.
    ``short``: a file named by its path is named by its file name alone (the terminal's table;
    the report and identification.json keep the path)."""
    bounds = fit.info.get("bounds")
    if bounds is None:
        return "none"
    source = bounds["source"]
    if short:
        head, sep, tail = source.partition(" [")
        if "/" in head or "\\" in head:
            source = Path(head).name + sep + tail
    parts = []
    if bounds["total_mass"] is not None:
        parts.append(f"total mass <= {bounds['total_mass']:g} kg")
    if bounds["bodies"]:
        parts.append(f"{len(bounds['bodies'])} bodies bounded")
    ranges = sum(len(r) for g in ("drives", "friction") for r in bounds.get(g, {}).values())
    if ranges:
        parts.append(f"{ranges} drive ranges")
    broken = fit.info.get("bounds_broken") or []
    held = "all hold" if not broken else f"{len(broken)} broken: " + "; ".join(broken)
    return f"from {source} ({', '.join(parts) or 'empty'}); {held}"


def next_step(fit, errors=None) -> str:
    """One line: what to do next, from the fit's checks, its poorly determined parameters and
    the validation errors against the noise floor."""
    poor = poorly_determined(fit)
    coords = fit.source.coordinates
    if not fit.consistent:
        return (
            "next: the parameters are no physical arm; use --method consistent (with --prior "
            "file) or richer excitation (dhdyn excite)"
        )
    if errors is None:
        return "next: validate on a second run (--validate RUN) before trusting the fit"
    above = [c for c, r in zip(coords, errors["noise_ratio"], strict=True) if r > NOISE_FLOOR_RATIO]
    if above and poor:
        return (
            f"next: {', '.join(above)} predict above the noise floor and {len(poor)} base "
            "parameters are poorly determined: longer or richer excitation (dhdyn excite), a "
            "second run, or a prior (--prior file) for the links the data barely move"
        )
    if above:
        return (
            f"next: {', '.join(above)} predict above the noise floor while the parameters are "
            "well determined: the model misses something there (friction along another "
            "direction, a body, a spring) or the runs need the same filter (--cutoff)"
        )
    if poor:
        return (
            f"next: every coordinate is at its noise floor; {len(poor)} base parameters are "
            "poorly determined (flagged): a second run or richer excitation pins them down"
        )
    return "next: nothing to fix: every coordinate is at its noise floor and every parameter set"


def write_json(fit, path, errors=None) -> Path:
    """``identification.json``: the machine-readable report.

    Keys: ``robot``, ``method``, ``runs``, ``samples``, ``equations``, ``condition_number``,
    ``processing`` (cutoff, filter_order, trim, min_velocity), ``noise`` (coordinate ->
    sigma), ``parameters`` (one object per base parameter: ``name``, ``value``, ``std``,
    ``poorly_determined``), ``checks`` (``what``, ``ok``, ``value``, ``detail``),
    ``effort_lag`` (:func:`effort_lag_json`, null without a lag),
    ``consistent``, ``bounds`` (the consistent fit's plausibility bounds: ``source``,
    ``total_mass``, ``bodies``, ``broken``; null without), ``next_step`` and, with a
    validation run, ``validation`` with ``run``, ``rms``, ``noise_ratio`` and
    ``relative_error`` (coordinate -> value), plus ``relative_error_actuators`` (actuator
    -> value) where there is a transmission.
    """
    import json

    robot = fit.source
    p = fit.processing
    poor = set(poorly_determined(fit))
    data = {
        "robot": robot.name,
        "method": fit.method,
        "runs": list(fit.runs),
        "samples": fit.samples,
        "equations": fit.equations,
        "condition_number": float(fit.condition_number),
        "processing": None
        if p is None
        else {
            "cutoff": p.cutoff,
            "filter_order": p.order,
            "trim": p.trim,
            "min_velocity": p.min_velocity,
        },
        "effort_lag": effort_lag_json(fit),
        "noise": dict(zip(robot.coordinates, map(float, fit.sigma), strict=True)),
        "parameters": [
            {"name": n, "value": float(v), "std": float(s), "poorly_determined": n in poor}
            for n, v, s in zip(fit.names, fit.values, fit.std, strict=True)
        ],
        "checks": [
            {"what": c.what, "ok": bool(c.ok), "value": float(c.value), "detail": c.detail}
            for c in fit.checks
        ],
        "consistent": fit.consistent,
        "bounds": None
        if fit.info.get("bounds") is None
        else {**fit.info["bounds"], "broken": list(fit.info.get("bounds_broken") or [])},
        "next_step": next_step(fit, errors),
    }
    if errors is not None:
        coords = robot.coordinates
        validation = {
            "run": errors["name"],
            "rms": dict(zip(coords, map(float, errors["rms"]), strict=True)),
            "noise_ratio": dict(zip(coords, map(float, errors["noise_ratio"]), strict=True)),
            "relative_error": dict(zip(coords, map(float, errors["relative"]), strict=True)),
        }
        if errors["actuators"] is not None:
            validation["relative_error_actuators"] = dict(
                zip(errors["actuators"], map(float, errors["relative_actuators"]), strict=True)
            )
        data["validation"] = validation
    path = Path(path)
    path.write_text(json.dumps(data, indent=2, allow_nan=True) + "\n")
    return path


def effort_lag_json(fit) -> dict | None:
    """The effort lag for identification.json: ``lags`` (effort -> s), ``given`` ("auto", s or
    effort -> s), ``source`` ("effort_lag" or "robot file") and, for auto, ``max_lag`` and
    ``relative_residual`` (effort -> per lag tried, ``candidates`` s); null without a lag."""
    info = fit.info.get("effort_lag")
    if info is None:
        return None
    out = {"lags": {k: float(v) for k, v in info["lags"].items()}}
    given = info["given"]
    out["given"] = {k: float(v) for k, v in given.items()} if isinstance(given, dict) else given
    out["source"] = info["source"]
    for key in ("max_lag", "candidates", "relative_residual"):
        if key in info:
            out[key] = info[key]
    return out


def plot_validation(fit, errors, path) -> Path:
    robot = fit.source
    n = robot.dof
    fig, axes = plt.subplots(n, 1, figsize=(8, 1.2 + 1.8 * n), dpi=DPI, sharex=True, squeeze=False)
    for k, (ax, c, kind) in enumerate(
        zip(axes[:, 0], robot.coordinates, robot.model.coordinate_kinds, strict=True)
    ):
        unit = UNITS[kind]["effort"]
        ax.plot(errors["t"], errors["measured"][:, k], color="#9e9e9e", lw=0.8, label="measured")
        ax.plot(errors["t"], errors["predicted"][:, k], color="C0", lw=1.2, label="predicted")
        ax.set_ylabel(f"{plain(c)} ({unit})")
        ax.set_title(
            f"RMS error {errors['rms'][k]:.3g} {unit} ({100 * errors['relative'][k]:.2f} %), "
            f"noise estimate {errors['sigma'][k]:.3g}",
            fontsize=8,
            loc="left",
        )
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time t (s)")
    fig.suptitle(
        plain(f"{robot.name}: measured vs predicted torque on {errors['name']} ({fit.method})")
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def plot_parameters(fit, path) -> Path:
    """Per base parameter: its distance from the file's value in standard deviations, and
    its relative standard deviation."""
    file_values = fit.K @ fit.source.parameter_vector()
    b = len(fit.names)
    x = np.arange(b)
    std = np.where(fit.std > 0, fit.std, np.nan)
    z = (fit.values - file_values) / std
    rel = 100 * fit.std / np.maximum(np.abs(fit.values), 1e-300)
    fig, (ax1, ax2) = plt.subplots(
        2, 1, figsize=(max(8, 0.28 * b), 6.0), dpi=DPI, sharex=True, height_ratios=(1, 1)
    )
    ax1.axhspan(-2, 2, color="#e0e0e0", label="within 2 std")
    ax1.plot(x, np.clip(z, -10, 10), "o", ms=4, color="C0")
    ax1.set_ylabel("(identified - file) / std")
    ax1.set_ylim(-10.5, 10.5)
    ax1.legend(fontsize=8, loc="upper right")
    ax1.set_title(
        f"{plain(fit.source.name)}: {b} base parameters ({fit.method}), cond(W) = "
        f"{fit.condition_number:.3g}; clipped at +-10"
    )
    ax2.semilogy(x, rel, "s", ms=4, color="C1")
    ax2.set_ylabel("std / |identified| (%)")
    ax2.set_xticks(x)
    ax2.set_xticklabels([plain(n) for n in fit.names], rotation=90, fontsize=7)
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def _table(headers, rows, align=None) -> list[str]:
    align = align or ["l"] * len(headers)
    rule = ["---:" if a == "r" else "---" for a in align]
    out = ["| " + " | ".join(headers) + " |", "| " + " | ".join(rule) + " |"]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return out


def write_report(fit, out_dir, validate=None) -> Path:
    """``identification.md`` and plots in ``out_dir``; returns the Markdown's path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lines = _summary_lines(fit)
    if validate is not None:
        errors = validation_errors(fit, validate)
        plot_validation(fit, errors, out / "validation.png")
        lines += _validation_lines(fit, errors)
    else:
        errors = None
    plot_parameters(fit, out / "parameters.png")
    lines += _parameter_lines(fit)
    lines += _check_lines(fit)
    lines += ["", "## Next step", "", md(next_step(fit, errors)), ""]
    path = out / "identification.md"
    path.write_text("\n".join(lines) + "\n")
    write_json(fit, out / "identification.json", errors)
    return path


def _summary_lines(fit) -> list[str]:
    """The report's title and its summary: method, runs, cond(W), noise, consistency."""
    robot = fit.source
    lines = [
        f"# Identification of {md(robot.name)}",
        "",
        f"Method **{fit.method}**, from {len(fit.runs)} run(s) "
        f"({', '.join(md(r) for r in fit.runs)}): {fit.samples} samples, {fit.equations} "
        "equations (near-zero-velocity ones left out).",
        "",
        "- condition number of the stacked base regressor cond(W) = "
        f"**{fit.condition_number:.4g}**",
        f"- base parameters: {len(fit.names)} of {len(robot.parameters)} standard parameters",
        "- noise estimate (residual standard deviation) per coordinate: "
        + ", ".join(f"{md(c)} {s:.3g}" for c, s in zip(robot.coordinates, fit.sigma, strict=True)),
        f"- physically consistent: **{'yes' if fit.consistent else 'no'}** (checks below)",
    ]
    lines.append(f"- {md(lag_summary(fit))}")
    if "solve_time" in fit.info:
        lines.append(
            f"- consistent fit: solver status {fit.info['status']}, {fit.info['solve_time']:.2f} s"
        )
        lines.append(f"- plausibility bounds: {md(bounds_summary(fit))}")
    return lines


def lag_summary(fit) -> str:
    """One line: the effort lag the fit applied, per logged effort, and where it comes from."""
    info = fit.info.get("effort_lag")
    if not fit.effort_lag or info is None:
        return "effort lag: none (efforts paired with the state of their own sample)"
    lags = ", ".join(f"{name} {1000 * s:.4g} ms" for name, s in fit.effort_lag.items())
    if info.get("given") == "auto":
        how = f"chosen on the fit's runs, 0-{1000 * info['max_lag']:.4g} ms tried"
    else:
        how = "as given"
    if info.get("source") == "robot file":
        how += ", the robot file's [identification] effort_lag"
    return (
        f"effort lag ({how}): {lags}; each effort paired with the state its lag earlier, "
        "in the validation too"
    )


def _validation_lines(fit, errors) -> list[str]:
    """The validation section: torque errors per coordinate (and per actuator) beside the
    noise estimate."""
    robot = fit.source
    lines = [
        "",
        f"## Validation on {md(errors['name'])}",
        "",
        "Torques predicted by the identified base parameters against the measured ones, on a "
        "run not used in the fit. At the noise floor the RMS error equals the noise estimate.",
        "",
        "![measured vs predicted torque](validation.png)",
        "",
    ]
    rows = [
        (md(c), f"{e:.4g}", f"{100 * r:.3f} %", f"{s:.4g}", f"{e / s:.3f}" if s > 0 else "-")
        for c, e, r, s in zip(
            robot.coordinates, errors["rms"], errors["relative"], errors["sigma"], strict=True
        )
    ]
    lines += _table(
        ["coordinate", "RMS error", "relative error", "noise estimate", "RMS / noise"],
        rows,
        "lrrrr",
    )
    lines += [
        "",
        "Relative error ||tau - tau_pred|| / ||tau|| per coordinate (the per-joint error of "
        "the literature); RMS / noise near 1 is the noise floor: the model explains all but "
        f"the sensor's noise (above {NOISE_FLOOR_RATIO}: it does not).",
    ]
    if errors["actuators"] is not None:
        lines += ["", "The same relative error of the actuator efforts (A^T tau):", ""]
        lines += _table(
            ["actuator", "relative error"],
            [
                (md(a), f"{100 * r:.3f} %")
                for a, r in zip(errors["actuators"], errors["relative_actuators"], strict=True)
            ],
            "lr",
        )
    return lines


def _parameter_lines(fit) -> list[str]:
    """The base-parameter section: identified value, std and the file's value of each, the
    poorly determined marked."""
    file_values = fit.K @ fit.source.parameter_vector()
    lines = [
        "",
        "## Base parameters",
        "",
        "![base parameters: distance from the file in std, relative std](parameters.png)",
        "",
        "Each base parameter is a combination of the standard ones (`robot.base_parameters()`); "
        "std is its standard deviation from the fit's covariance.",
        "",
    ]
    poor = set(poorly_determined(fit))
    if poor:
        lines += [
            f"**{len(poor)} poorly determined** (std above the value, marked **!**): "
            + ", ".join(md(n) for n in fit.names if n in poor),
            "",
        ]
    rows = []
    for name, v, s, f in zip(fit.names, fit.values, fit.std, file_values, strict=True):
        rel = f"{100 * s / abs(v):.2f} %" if v != 0 else "-"
        flag = " **!**" if name in poor else ""
        rows.append((md(name) + flag, f"{v:.6g}", f"{s:.3g}", rel, f"{f:.6g}"))
    lines += _table(
        ["base parameter", "identified", "std", "std / value", "robot file"], rows, "lrrrr"
    )
    return lines


def _check_lines(fit) -> list[str]:
    """The physical-checks section: each check, whether it passes, its value."""
    lines = ["", "## Physical checks", ""]
    lines.append(
        "Every body's pseudo-inertia matrix must be positive semidefinite (Wensing et al.), which "
        "implies a non-negative mass and a centre of mass and inertia a real body can have; "
        "friction, rotor inertias and spring stiffnesses non-negative. Checked on the standard "
        "parameters of the fit."
    )
    lines.append("")
    lines += _table(
        ["check", "passes", "value", "of"],
        [
            (md(c.what), "yes" if c.ok else "**no**", f"{c.value:.4g}", md(c.detail))
            for c in fit.checks
        ],
        "llrl",
    )
    return lines
