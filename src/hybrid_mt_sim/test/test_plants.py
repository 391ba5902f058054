"""Tests of the identified axis plants and their ZOH discretisation (hybrid_mt_sim.plants)."""

import numpy as np
import pytest
import scipy.signal

from hybrid_mt_sim.plants import (
    AXIS_NAMES,
    BASE_X_TF,
    BASE_Y_TF,
    LEG_TF,
    PAPER_TRANSFER_FUNCTIONS,
    AxisTransferFunction,
    DiscretePlantBank,
    axis_models_with_overrides,
    balanced_state_space,
    paper_axis_models,
)

REL_TOL = 1e-9


def rel_err(y, y_ref):
    """max|err| / max|y_ref| over the whole record."""
    return np.max(np.abs(y - y_ref)) / np.max(np.abs(y_ref))


def analytic_zoh_response(num, den, u, dt_s):
    """Independent reference: superposition of shifted step responses from partial fractions.

    For a strictly proper G with distinct poles p_i and residues r_i, the unit-step response is
    s(t) = G(0) + sum_i (r_i / p_i) exp(p_i t).  A staircase u (u[k] held over [k dt, (k+1) dt))
    gives y(t) = sum_k (u[k] - u[k-1]) s(t - k dt).  Returns y at t = dt, 2 dt, ..., K dt.
    """
    r, p, k = scipy.signal.residue(num, den)
    assert len(k) == 0 or np.all(np.asarray(k) == 0)
    g0 = num[-1] / den[-1]
    n_steps = len(u)
    t = np.arange(1, n_steps + 1) * dt_s
    du = np.diff(np.concatenate([[0.0], u]))
    y = np.zeros(n_steps)
    for j in np.flatnonzero(du):
        tau = t[j:] - j * dt_s
        step = g0 + np.real(np.exp(np.outer(tau, p)) @ (r / p))
        y[j:] += du[j] * step
    return y


def lsim_zoh_response(num, den, u, dt_s):
    """scipy.signal.lsim with interp=False (input held between samples); y at dt, ..., K dt."""
    n_steps = len(u)
    t = np.arange(n_steps + 1) * dt_s
    u_ext = np.concatenate([u, [u[-1]]])  # last sample only sets the (unused) final hold
    _, y, _ = scipy.signal.lsim((list(num), list(den)), u_ext, t, interp=False)
    return y[1:]


def staircase(rng, n_steps, max_hold=50):
    """Random piecewise-constant command, each level held over a whole number of steps."""
    levels = []
    while len(levels) < n_steps:
        levels += [rng.uniform(-1.0, 1.0)] * int(rng.integers(1, max_hold + 1))
    return np.array(levels[:n_steps])


@pytest.fixture(scope="module")
def bank():
    return DiscretePlantBank.from_paper(dt_s=0.01)


def test_axis_names_and_paper_data():
    assert AXIS_NAMES == ("leg_1", "leg_2", "leg_3", "leg_4", "leg_5", "leg_6", "base_x", "base_y")
    assert all(PAPER_TRANSFER_FUNCTIONS[f"leg_{i}"] == LEG_TF for i in range(1, 7))
    assert PAPER_TRANSFER_FUNCTIONS["base_x"] == BASE_X_TF
    assert PAPER_TRANSFER_FUNCTIONS["base_y"] == BASE_Y_TF
    assert LEG_TF == ((0.1479, 3.161, 297.8), (1.0, 18.79, 1142.0, 651.2))
    assert BASE_X_TF == ((0.237, 9.691, 462.2), (1.0, 12.79, 2526.0, 43.27))
    assert BASE_Y_TF == ((0.2041, 19.76, 878.7, 18840.0), (1.0, 48.05, 2865.0, 110900.0, 9507.0))


def test_bank_shapes_and_orders(bank):
    assert bank.axis_names == AXIS_NAMES
    assert bank.orders == (3, 3, 3, 3, 3, 3, 3, 4)
    assert bank.state_size == 4
    assert bank.ad.shape == (8, 4, 4) and bank.bd.shape == (8, 4)
    assert bank.cd.shape == (8, 4) and bank.dd.shape == (8,)
    assert np.all(bank.dd == 0.0)  # all three models strictly proper
    # padding rows/columns are exactly zero
    for i, k in enumerate(bank.orders):
        assert np.all(bank.ad[i, k:, :] == 0) and np.all(bank.ad[i, :, k:] == 0)
        assert np.all(bank.bd[i, k:] == 0) and np.all(bank.cd[i, k:] == 0)
    assert bank.initial_state(3).shape == (3, 8, 4)


@pytest.mark.parametrize("dt_s", [0.01, 0.002, 0.05])
@pytest.mark.parametrize("axis", ["leg_1", "base_x", "base_y"])
def test_zoh_matches_continuous_model(axis, dt_s):
    bank = DiscretePlantBank.from_paper(dt_s=dt_s)
    a = AXIS_NAMES.index(axis)
    num, den = PAPER_TRANSFER_FUNCTIONS[axis]
    n_steps = int(round(30.0 / dt_s))
    rng = np.random.default_rng(1234)
    for u in (np.ones(n_steps), staircase(rng, n_steps)):
        commands = np.zeros((1, n_steps, bank.n_axes))
        commands[0, :, a] = u
        _, y = bank.run(bank.initial_state(1), commands)
        y_axis = y[0, :, a]
        assert rel_err(y_axis, lsim_zoh_response(num, den, u, dt_s)) < REL_TOL
        assert rel_err(y_axis, analytic_zoh_response(num, den, u, dt_s)) < REL_TOL


def test_all_axes_at_once_match_references(bank):
    """Independent staircases on all 8 axes simultaneously (no cross-talk between axes)."""
    rng = np.random.default_rng(7)
    n_steps = 1500
    commands = np.stack([staircase(rng, n_steps) for _ in AXIS_NAMES], axis=-1)[None]
    _, y = bank.run(bank.initial_state(1), commands)
    for a, name in enumerate(AXIS_NAMES):
        num, den = PAPER_TRANSFER_FUNCTIONS[name]
        assert (
            rel_err(y[0, :, a], analytic_zoh_response(num, den, commands[0, :, a], bank.dt_s))
            < REL_TOL
        )


def test_dc_gains(bank):
    expected = np.array([297.8 / 651.2] * 6 + [462.2 / 43.27, 18840.0 / 9507.0])
    np.testing.assert_allclose(bank.dc_gain(), expected, rtol=1e-15)
    np.testing.assert_allclose(bank.dc_gain()[[0, 6, 7]], [0.457, 10.68, 1.98], atol=5e-3)
    np.testing.assert_allclose(bank.discrete_dc_gain(), expected, rtol=1e-9)


def test_discrete_steady_state_equals_dc_gain(bank):
    """Iterating the padded bank to its fixed point gives the DC gain on every axis."""
    u = np.ones((1, bank.n_axes))
    # the padding block of (I - A_d) is the identity, so the padded system is solvable as is
    x_ss = np.linalg.solve(
        np.eye(bank.state_size)[None] - bank.ad, (bank.bd * u[0][:, None])[..., None]
    )[None, ..., 0]
    np.testing.assert_allclose(bank.output(x_ss, u)[0], bank.dc_gain(), rtol=1e-9)


def test_population_members_equal_single_runs(bank):
    rng = np.random.default_rng(42)
    population, n_steps = 7, 300
    commands = rng.uniform(-1.0, 1.0, size=(population, n_steps, bank.n_axes))
    x0 = rng.normal(size=(population, bank.n_axes, bank.state_size))
    for a, k in enumerate(bank.orders):
        x0[:, a, k:] = 0.0
    xb, yb = bank.run(x0, commands)
    for p in range(population):
        xs, ys = bank.run(x0[p : p + 1], commands[p : p + 1])
        assert np.array_equal(ys[0], yb[p])
        assert np.array_equal(xs[0], xb[p])


def test_step_does_not_modify_inputs_and_output_consistent(bank):
    rng = np.random.default_rng(3)
    x = rng.normal(size=(2, 8, 4))
    u = rng.normal(size=(2, 8))
    x_copy, u_copy = x.copy(), u.copy()
    x1, y1 = bank.step(x, u)
    assert np.array_equal(x, x_copy) and np.array_equal(u, u_copy)
    assert np.array_equal(y1, bank.output(x1, u))


def test_balanced_realisation_is_well_conditioned_and_exact(bank):
    for i, k in enumerate(bank.orders):
        assert np.linalg.cond(bank.ad[i, :k, :k]) < 10.0
    # same transfer function as the paper's coefficients, checked by frequency response
    w = np.logspace(-3, 3, 61)
    for model in paper_axis_models()[5:]:
        ss = balanced_state_space(model)
        s = 1j * w
        g_ref = np.polyval(model.num, s) / np.polyval(model.den, s)
        g = np.array(
            [
                (ss.C @ np.linalg.solve(si * np.eye(ss.nstates) - ss.A, ss.B) + ss.D)[0, 0]
                for si in s
            ]
        )
        np.testing.assert_allclose(g, g_ref, rtol=1e-12)


def test_overrides_replace_only_named_axes():
    models = axis_models_with_overrides({"base_x": {"num": [2.0], "den": [1.0, 4.0]}})
    assert [m.name for m in models] == list(AXIS_NAMES)
    assert models[6] == AxisTransferFunction("base_x", (2.0,), (1.0, 4.0))
    assert models[:6] + models[7:] == paper_axis_models()[:6] + paper_axis_models()[7:]
    bank = DiscretePlantBank(models, dt_s=0.01)
    assert bank.orders == (3, 3, 3, 3, 3, 3, 1, 4)
    np.testing.assert_allclose(bank.dc_gain()[6], 0.5)
    np.testing.assert_allclose(bank.discrete_dc_gain()[6], 0.5, rtol=1e-12)


@pytest.mark.parametrize(
    "overrides",
    [
        {"base_z": {"num": [1.0], "den": [1.0, 1.0]}},
        {"base_x": {"num": [1.0]}},
        {"base_x": {"num": [1.0, 0.0, 0.0], "den": [1.0, 1.0]}},  # improper
        {"base_x": {"num": [1.0], "den": [0.0, 1.0]}},
        {"base_x": {"num": [float("nan")], "den": [1.0, 1.0]}},
    ],
)
def test_bad_overrides_rejected(overrides):
    with pytest.raises(ValueError):
        axis_models_with_overrides(overrides)


def test_shape_and_parameter_validation(bank):
    with pytest.raises(ValueError, match="state"):
        bank.step(np.zeros((1, 8, 3)), np.zeros((1, 8)))
    with pytest.raises(ValueError, match="command"):
        bank.step(np.zeros((2, 8, 4)), np.zeros((1, 8)))
    with pytest.raises(ValueError, match="population"):
        bank.initial_state(0)
    with pytest.raises(ValueError, match="dt_s"):
        DiscretePlantBank.from_paper(dt_s=0.0)
