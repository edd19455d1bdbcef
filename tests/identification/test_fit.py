"""Fits on simulated data with the true parameters known.

The truth is the robot file's parameters; the measured torques are its inverse dynamics on an
analytic trajectory plus a torque sensor's noise (identification_support.TORQUE_NOISE). Checks:
the estimates lie within their reported uncertainty (a chi-square test on the whole vector and
per parameter), the validation-run error is the noise, the consistent fit passes its checks
where plain least squares on poor data does not, and the identified file reloads.
"""

from __future__ import annotations

import numpy as np
import pytest
from identification_support import (
    FALSE_ALARM,
    TORQUE_NOISE,
    chi2_interval,
    model_error_bound,
    noise_ratio_band,
    residual_dof,
    simulated_run,
    trajectory,
    validation_statistics,
)
from scipy.stats import chi2, norm

import dhdyn
from dhdyn.identification import excitation, identify, physical_checks
from dhdyn.identification.fit import base_of, parameter_structure

SAMPLES = 400
# the shipped models with parameters to identify; dvrk-psm joins when it ships
MODELS = [m for m in ("puma560", "puma560-drives", "dvrk-psm") if m in dhdyn.shipped_models()]
CHI2_LEVEL = 1 - FALSE_ALARM  # the chi-square test fails by chance once in 1000 seeds


@pytest.fixture(scope="module")
def puma():
    # The file's link 1 is only the inertia about joint 1 (Iyy), not a physical tensor, and its
    # link 3 breaks the triangle inequality (Ixx + Izz = 0.0785 < Iyy = 0.086 kg m^2): give
    # link 1 Ixx = Izz = Iyy and link 3 Izz = 0.025 so that the truth is a physical arm.
    return dhdyn.load("puma560").with_constants(I1xx=0.35, I1zz=0.35, I3zz=0.025)


@pytest.fixture(scope="module", params=MODELS)
def model_runs(request):
    """A robot, a run on an optimised excitation (a few iterations: the data of a real
    identification) and a validation run on another trajectory, with its noise-free torques."""
    robot = dhdyn.load(request.param)
    exc = excitation(robot, period=6.0, harmonics=4, samples=30, starts=3, max_iterations=4)
    fit_run, _ = simulated_run(robot, exc.trajectory, SAMPLES, seed=1, name="fit")
    val_run, val_clean = simulated_run(
        robot, trajectory(robot, seed=4), SAMPLES, seed=2, name="val"
    )
    return robot, (fit_run, val_run, val_clean)


@pytest.fixture(scope="module")
def runs(puma):
    exc = excitation(puma, period=6.0, harmonics=4, samples=30, starts=3, max_iterations=4)
    fit_run, _ = simulated_run(puma, exc.trajectory, SAMPLES, seed=1, name="fit")
    val_run, val_clean = simulated_run(puma, trajectory(puma, seed=4), SAMPLES, seed=2, name="val")
    return fit_run, val_run, val_clean


def _chi2(fit, truth):
    d = fit.values - truth
    return float(d @ np.linalg.solve(fit.covariance, d))


@pytest.mark.parametrize("method", ["ols", "wls", "consistent"])
def test_recovers_the_base_parameters_within_their_uncertainty(model_runs, method):
    robot, (fit_run, val_run, val_clean) = model_runs
    fit = identify(
        robot, [fit_run], method=method, prior="file" if method == "consistent" else None
    )
    truth = base_of(robot).values()
    b = len(truth)
    assert len(fit.names) == b
    assert _chi2(fit, truth) < chi2.ppf(CHI2_LEVEL, b)
    # each estimate within its own std: |z| below the two-sided normal quantile, Bonferroni
    # over the b parameters
    assert np.all(np.abs(fit.values - truth) < norm.isf(FALSE_ALARM / (2 * b)) * fit.std)
    # the noise estimate is the sensor's: sigma_hat^2 dof / sigma^2 is chi2(dof)
    lo, hi = noise_ratio_band(residual_dof(fit))
    assert np.all((lo < fit.sigma / TORQUE_NOISE) & (fit.sigma / TORQUE_NOISE < hi)), fit.sigma
    # validation on another run: the error is that run's noise plus the fit's own parameter
    # uncertainty seen through the new run's regressor, a chi2(T) per coordinate. (Its RMS is
    # not the noise alone: with a short excitation a poorly excited direction shows as a
    # larger error on another trajectory, up to 1.3x the noise on dvrk-psm's pitch, and that
    # is what the fit's covariance predicts.)
    stats = validation_statistics(fit, val_run, TORQUE_NOISE)
    lo, hi = chi2_interval(len(val_run.t), FALSE_ALARM / robot.dof)
    assert np.all((lo < stats) & (stats < hi)), (stats, lo, hi)
    # and the prediction is as close to the noise-free torques as the covariance says
    model_error = fit.predict(val_run) - val_clean
    assert np.sqrt(np.mean(model_error**2)) < model_error_bound(fit, val_run)
    if method == "consistent":
        assert fit.consistent


def test_std_matches_the_scatter_over_noise_draws(puma):
    """The reported std is the spread of the estimates over independent noise draws."""
    traj = trajectory(puma, seed=3)
    estimates, stds, covariances = [], [], []
    for seed in range(12):
        run, _ = simulated_run(puma, traj, 200, seed=100 + seed)
        fit = identify(puma, run, method="ols")
        estimates.append(fit.values)
        stds.append(fit.std)
        covariances.append(fit.covariance)
    estimates = np.array(estimates)
    draws, b = estimates.shape
    # each parameter: spread^2 (draws - 1) / std^2 is chi2(draws - 1), Bonferroni over b
    ratio = np.std(estimates, axis=0, ddof=1) / np.mean(stds, axis=0)
    lo, hi = noise_ratio_band(np.full(b, draws - 1.0))
    assert np.all((lo < ratio) & (ratio < hi)), (ratio, lo[0], hi[0])
    # all at once, correlations included: the scatter whitened by the mean covariance is
    # chi2((draws - 1) b); a covariance off by a common factor fails here first
    d = estimates - estimates.mean(axis=0)
    cov = np.mean(covariances, axis=0)
    whitened = float(np.sum(d * np.linalg.solve(cov, d.T).T))
    lo, hi = chi2_interval((draws - 1) * b)
    assert lo < whitened < hi, (whitened, lo, hi)


# The PUMA's published link 1 and link 3 are not physical bodies (see the puma fixture)
PHYSICAL = {
    "puma560": {"I1xx": 0.35, "I1zz": 0.35, "I3zz": 0.025},
    "puma560-drives": {"I1xx": 0.35, "I1zz": 0.35, "I3zz": 0.025},
    "dvrk-psm": {},
}


@pytest.mark.parametrize("name", [m for m in PHYSICAL if m in dhdyn.shipped_models()])
def test_consistent_fit_passes_its_checks_where_least_squares_does_not(name, tmp_path):
    """Poor data: a short, small motion with a noisy sensor."""
    puma = dhdyn.load(name).with_constants(**PHYSICAL[name])
    run, _ = simulated_run(puma, trajectory(puma, seed=5, shrink=0.3), 120, noise=0.2, seed=9)
    ols = identify(puma, run, method="ols")
    consistent = identify(puma, run, method="consistent", prior="file")
    structure = parameter_structure(puma)
    assert all(c.ok for c in physical_checks(puma.parameter_vector(), structure))  # the truth
    assert not ols.consistent
    assert sum(not c.ok for c in ols.checks) >= 2
    assert consistent.consistent
    assert np.all(consistent.parameters[list(structure.nonnegative)] >= 0)  # exactly: the loader's
    # independent of the fit's own checks: every pseudo-inertia's eigenvalues
    from dhdyn.model.inertial import pseudo_inertia

    for _, k in structure.bodies:
        eig = np.linalg.eigvalsh(pseudo_inertia(consistent.parameters[k : k + 10]))
        assert eig.min() > -1e-7 * max(eig.max(), 1e-9)
    # its standard parameters are the base ones it reports
    np.testing.assert_allclose(consistent.K @ consistent.parameters, consistent.values, atol=1e-12)
    # least squares cannot be written as a robot; the consistent fit can, and reloads
    with pytest.raises(ValueError, match="not physical|zero or negative mass"):
        ols.robot  # noqa: B018
    path = consistent.write_robot(tmp_path / "identified.toml")
    robot = dhdyn.load(path)
    assert robot.name == f"{name}-identified"
    rng = np.random.default_rng(0)
    q, qd, qdd = rng.normal(size=(3, 20, robot.dof))
    np.testing.assert_allclose(
        robot.inverse_dynamics(q, qd, qdd), consistent.predict((q, qd, qdd)), atol=1e-6
    )


def test_consistent_fit_reaches_the_least_squares_optimum_when_no_constraint_binds():
    """A physical arm with a margin (every pseudo-inertia's smallest eigenvalue above 1e-5) on
    precise data (torque noise 1e-4: the estimates' spread lies far inside that margin): the
    weighted least-squares estimate is itself consistent, so it is the consistent fit's optimum
    (without a prior, the same convex problem unconstrained). Checked by the distance between
    the two in the units of the estimate's covariance, which a solver stopping short of the
    optimum shows (with the data term scaled to ||R11|| = 1, the fit stopped 2e4 units away)."""
    from dhdyn.model.inertial import pseudo_inertia

    robot = dhdyn.load("puma560").with_constants(m1=5.0, I1xx=0.35, I1zz=0.35, I3zz=0.025)
    truth = robot.parameter_vector()
    for _, k in parameter_structure(robot).bodies:
        assert np.linalg.eigvalsh(pseudo_inertia(truth[k : k + 10])).min() > 1e-5
    run, _ = simulated_run(robot, trajectory(robot, seed=3), SAMPLES, noise=1e-4, seed=4)
    wls = identify(robot, run, method="wls")
    consistent = identify(robot, run, method="consistent", prior="file", prior_weight=0.0)
    assert consistent.consistent
    d = consistent.values - wls.values
    assert float(d @ np.linalg.solve(wls.covariance, d)) < 1e-6


def test_weighted_fit_finds_each_coordinates_noise(puma, runs):
    noise = np.array([0.2, 0.2, 0.05, 0.01, 0.01, 0.01])
    run, _ = simulated_run(puma, trajectory(puma, seed=3), SAMPLES, noise=noise, seed=4)
    wls = identify(puma, run, method="wls")
    ols = identify(puma, run, method="ols")
    lo, hi = noise_ratio_band(residual_dof(wls))
    assert np.all((lo < wls.sigma / noise) & (wls.sigma / noise < hi)), wls.sigma / noise
    truth = base_of(puma).values()
    assert _chi2(wls, truth) < chi2.ppf(CHI2_LEVEL, len(truth))
    # weighting helps the wrist, whose torques are small and its sensors quiet
    assert np.median(wls.std / ols.std) < 0.8


def test_stacked_runs_and_files(puma, runs, tmp_path):
    fit_run, val_run, _ = runs
    fit_run.save(tmp_path / "a.npz", puma.coordinates)
    val_run.save(tmp_path / "b.csv", puma.coordinates)
    from_files = identify(puma, [tmp_path / "a.npz", str(tmp_path / "b.csv")])
    in_memory = identify(puma, [fit_run, val_run])
    np.testing.assert_allclose(from_files.values, in_memory.values, rtol=1e-9, atol=1e-12)
    assert from_files.samples == 2 * SAMPLES


def test_near_zero_velocity_equations_are_left_out(puma, runs):
    fit_run = runs[0]
    fit = identify(puma, fit_run, min_velocity=0.2)
    assert fit.equations == int(np.sum(np.abs(fit_run.qd) >= 0.2)) < fit_run.q.size


def test_errors(puma, runs):
    fit_run = runs[0]
    with pytest.raises(ValueError, match="method must be one of"):
        identify(puma, fit_run, method="mle")
    still = dhdyn.identification.Run(
        t=fit_run.t, q=np.zeros_like(fit_run.q), tau=fit_run.tau, qd=fit_run.qd, qdd=fit_run.qdd * 0
    )
    with pytest.raises(ValueError, match="do not excite every base parameter"):
        identify(puma, still)
    with pytest.raises(ValueError, match="prior vector must have 60"):
        identify(puma, fit_run, method="consistent", prior=np.ones(3))
    with pytest.raises(ValueError, match="2 coordinates, but puma560 has 6"):
        identify(puma, dhdyn.identification.Run(t=[0, 1], q=np.zeros((2, 2)), tau=np.zeros((2, 2))))


def test_compiled_regressor_gives_the_numpy_fit(tmp_path, monkeypatch):
    """backend="compiled" builds the generated-C regressor (cached) and fits the same."""
    monkeypatch.setenv("DHDYN_CACHE_DIR", str(tmp_path))
    robot = dhdyn.load("planar-2r")
    run, _ = simulated_run(robot, trajectory(robot, seed=1), 200, seed=3)
    numpy_fit = identify(robot, run, method="wls", backend="numpy")
    from dhdyn.identification.fit import CompiledBase, base_regressor_for

    try:
        compiled = base_regressor_for(robot, "compiled")
    except dhdyn.CompilerError:
        pytest.skip("no C compiler")
    assert isinstance(compiled, CompiledBase)
    assert isinstance(base_regressor_for(robot, "auto"), CompiledBase)  # now in the cache
    fit = identify(robot, run, method="wls", backend="compiled")
    np.testing.assert_allclose(fit.values, numpy_fit.values, rtol=1e-10, atol=1e-12)
    with pytest.raises(ValueError, match="backend must be one of"):
        identify(robot, run, backend="gpu")


def test_from_positions_and_torques_alone(puma):
    """A logger's run: q with encoder noise and tau at 500 Hz, no rates. Filtered (zero phase)
    and differentiated, the fit predicts another run to the torque noise."""
    traj = trajectory(puma, seed=3)
    rate, n = 500.0, 3000  # one 6 s period
    t = np.arange(n) / rate
    q, qd, qdd = traj.evaluate(t)
    rng = np.random.default_rng(5)
    tau = puma.inverse_dynamics(q, qd, qdd) + rng.normal(0, TORQUE_NOISE, q.shape)
    log = dhdyn.identification.Run(t=t, q=q + rng.normal(0, 1e-5, q.shape), tau=tau)
    fit = identify(puma, log, method="wls", cutoff=8.0, trim=100)
    val_run, _ = simulated_run(puma, trajectory(puma, seed=4), SAMPLES, seed=2)
    # the filter and the numerical derivatives add no error the covariance does not cover:
    # the validation statistics are chi2(T) (a filter bias would make them too large)
    stats = validation_statistics(fit, val_run, TORQUE_NOISE)
    lo, hi = chi2_interval(len(val_run.t), FALSE_ALARM / puma.dof)
    assert np.all((lo < stats) & (stats < hi)), (stats, lo, hi)


def test_nearest_consistent_moves_a_body_onto_the_physical_set_by_the_least_change():
    """A body whose pseudo-inertia has an eigenvalue of -eps (a thin plate past its limit) moves
    onto J >= 0 by eps in the Frobenius norm of J, and its inertia about the centre of mass is
    then one a robot file accepts; a body inside the physical set is left exactly as it is."""
    from dhdyn.identification.estimation import nearest_consistent
    from dhdyn.model.inertial import (
        inertial_from_parameters,
        parameters_from_inertial,
        pseudo_inertia,
    )

    rng = np.random.default_rng(4)
    for _ in range(20):
        com = rng.uniform(-0.2, 0.2, 3)
        a, b = rng.uniform(0.01, 0.3, 2)
        moments = np.array([a, b, a + b])  # a thin plate: on the triangle inequality's edge
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        Ic = Q @ np.diag(moments) @ Q.T
        entries = (Ic[0, 0], Ic[1, 1], Ic[2, 2], Ic[0, 1], Ic[0, 2], Ic[1, 2])
        pi = np.array(parameters_from_inertial(1.5, tuple(com), entries), dtype=float)
        # on the edge: J's zero eigenvalue is one of rounding, moved by rounding at most
        np.testing.assert_allclose(nearest_consistent(pi), pi, rtol=0, atol=1e-14)
        inside = np.array(parameters_from_inertial(1.5, tuple(com), (a, b, 0.9 * (a + b), 0, 0, 0)))
        np.testing.assert_array_equal(nearest_consistent(inside), inside)  # inside: unchanged
        w, V = np.linalg.eigh(pseudo_inertia(pi))
        w[0] = -1e-6  # past the edge
        J = (V * w) @ V.T
        sigma = J[:3, :3]
        I = np.trace(sigma) * np.eye(3) - sigma
        bad = np.array([J[3, 3], *J[:3, 3], I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])
        fixed = nearest_consistent(bad)
        J_fixed = pseudo_inertia(fixed)
        assert np.linalg.eigvalsh(J_fixed).min() > -1e-15
        assert np.linalg.norm(J_fixed - J) == pytest.approx(1e-6, rel=1e-6)
        mass, _, inertia = inertial_from_parameters(fixed)
        tensor = np.array(
            [
                [inertia[0], inertia[3], inertia[4]],
                [inertia[3], inertia[1], inertia[5]],
                [inertia[4], inertia[5], inertia[2]],
            ]
        )
        assert np.linalg.eigvalsh(tensor).min() > -1e-12 * max(1.0, float(mass))
