"""The stability certificate (hybrid_mt_control.stability): its radius is the growth the
nonlinear simulator shows, it covers what the contour term leaves undamped, and it refuses the
gains issue 25 found diverging."""

from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hybrid_mt_control.gains import Gains
from hybrid_mt_control.machine import load_machine
from hybrid_mt_control.stability import (
    Configuration,
    LoopModel,
    _distinct_rows,
    axis_margins,
    certify,
    configurations,
    spectral_radii,
)

ROOT = Path(__file__).resolve().parents[3]
UNSTABLE_THREE = ROOT / "test/fixtures/gains_three_2884bd6.yaml"
STILL = np.zeros(3)


@pytest.fixture(scope="module")
def model():
    return LoopModel.from_config(load_machine())


def file_gains(path: Path) -> Gains:
    p = yaml.safe_load(path.read_text())["ccpm_controller"]["ros__parameters"]
    return Gains(*(np.array(p[k], dtype=float) for k in ("kc", "ke", "kv")))


def single_axis(axis: int, kc: float, ke: float = 0.0, kp: float = 0.0, others=0.0) -> Gains:
    """``axis`` with these gains; the other axes at Kc 0.1, Kp 10 (a time constant of about
    1.4 s, measured) with ``others`` = 1, or without feedback with 0."""
    gains = [np.full(6, 0.1 * others), np.zeros(6), np.zeros(6), np.full(6, 10.0 * others)]
    gains[0][axis], gains[1][axis], gains[3][axis] = kc, ke, kp
    return Gains(gains[0], gains[1], gains[2], gains[3])


def test_a_batch_gives_each_members_radii(model):
    rng = np.random.default_rng(3)
    batch = Gains(
        rng.uniform(0, 2, (5, 6)),
        rng.uniform(0, 50, (5, 6)),
        np.zeros((5, 6)),
        rng.uniform(0, 20, (5, 6)),
    )
    configs = configurations(model)
    together = spectral_radii(batch, model, configs)
    for p in range(5):
        np.testing.assert_array_equal(together[p], spectral_radii(batch.member(p), model, configs))


def test_an_axis_without_kc_has_no_free_integrator(model):
    # E(n) feeds nothing when Kc = 0: its own eigenvalue 1 must not count against the loop.
    gains = single_axis(2, kc=0.0, kp=5.0)
    radius = spectral_radii(gains, model, [Configuration("still", STILL, STILL, (1, 1), 0)])
    assert radius[0, 0] < 1.0


def test_the_fixture_gains_three_is_refused_naming_the_axis(model):
    certificate = certify(file_gains(UNSTABLE_THREE), model)
    assert not certificate.proven
    assert certificate.refusal.startswith("axis ")
    assert "spectral radius" in certificate.refusal


def test_the_gain_margin_check_refuses_a_set_that_only_doubling_tips(model):
    # z alone, Kc 1 and Ke 60 standing still: stable as it is, unstable at twice the gains
    # (exact gain margin 1.54, measured).
    gains = single_axis(2, kc=1.0, ke=60.0, kp=1.0, others=1)
    as_is = spectral_radii(gains, model, [Configuration("still", STILL, STILL, (1, 1), 0)])
    assert as_is[0, 0] < 1.0
    certificate = certify(gains, model, with_margins=False)
    assert "gain margin below 2" in certificate.refusal and "axis z" in certificate.refusal


def test_along_the_path_a_coordinate_has_integral_action_only(model):
    """Ke does nothing along the tangent: x with Kc and Ke is stable across the path and standing
    still, and the radius along x is that of Kc alone."""
    gains = single_axis(0, kc=0.1, ke=5.0)
    along = Configuration("along x", np.array([1.0, 0, 0]), STILL, (1, 1), 0)
    still = Configuration("still", STILL, STILL, (1, 1), 0)
    kc_only = single_axis(0, kc=0.1)
    r_along, r_still = spectral_radii(gains, model, [along, still])[:, 0]
    assert r_still < 1.0
    assert r_along == pytest.approx(spectral_radii(kc_only, model, [still])[0, 0], abs=1e-12)


def test_the_classical_gain_margin_is_near_the_exact_one(model):
    """The margins' time-invariant approximation (the card as its phase average) against the
    exact periodic loop: the gain at which the radius reaches 1, one step late."""
    scales = np.geomspace(0.5, 30.0, 400)
    for axis, kc, ke in ((2, 0.5, 20.0), (0, 0.5, 20.0), (1, 0.1, 5.0)):
        gains = single_axis(axis, kc, ke)
        configs = [Configuration("still", STILL, STILL, (1, 1), 1, k) for k in scales]
        radius = spectral_radii(gains, model, configs)[:, 0]
        exact = scales[np.argmax(radius >= 1.0)]
        (classical,) = [
            m
            for m in axis_margins(gains, model, late_steps=(1,))
            if m.axis == "xyz"[axis] and m.mu == 1.0 and m.case == "across"
        ]
        assert classical.gain_margin == pytest.approx(exact, rel=0.15), (axis, exact)


def test_the_papers_law_cannot_settle_along_the_path(model):
    """Kc alone along x (Ke does not act there), any Kc from 1e-3 to 1: the slowest mode's time
    constant stays above 100 s, or the loop is unstable; with Kp it settles in seconds."""
    along_x = [
        Configuration("along x", np.array([1.0, 0, 0]), STILL, (mu, mu), d)
        for mu in (1.0, 0.5, 0.0)
        for d in (0, 1)
    ]
    for kc in np.geomspace(1e-3, 1.0, 13):
        radius = spectral_radii(single_axis(0, kc, others=1), model, along_x)[:, 0].max()
        assert radius > np.exp(-0.02 / 100.0), kc
    with_kp = spectral_radii(single_axis(0, 0.1, kp=10.0, others=1), model, along_x)[:, 0]
    assert with_kp.max() < np.exp(-0.02 / 5.0)


def test_an_axis_without_any_feedback_is_its_open_loop_plant_and_a_whisper_is_too_slow(model):
    """No gain at all on x: the controller closes no loop there, what is left is the base's own
    stable pole (58 s), outside the certificate (a controller with its zero defaults starts).
    A hair of integral action closes a loop that settles in minutes: refused."""
    assert certify(single_axis(0, kc=0.0, others=1), model, with_margins=False).proven
    refusal = certify(single_axis(0, kc=1e-4, others=1), model, with_margins=False).refusal
    assert refusal.startswith("axis x: settles too slowly"), refusal


def test_a_stable_set_is_certified_with_its_table(model):
    gains = Gains(np.full(6, 0.1), np.full(6, 1.0), np.zeros(6), np.full(6, 10.0))
    certificate = certify(gains, model)
    assert certificate.proven, certificate.refusal
    assert certificate.worst_radius < 1.0
    table = certificate.table()
    assert table.count("\n") == 1 + 6 * 3 * 2  # header + axis x mu x delay
    assert "still" in certificate.summary()


def test_a_batch_with_repeated_loops_gives_each_member_its_own_radii(model):
    """The batch shares one loop between pairs with the same parameters (duplicate members, Kv
    that does not enter, tangents Ke does not see): every member's radii are still its own,
    and the staged check (margin configurations first) decides as all at once."""
    from hybrid_mt_control.stability import CertificateLimits, proven

    rng = np.random.default_rng(7)
    kc, kp = rng.uniform(0.0, 1.0, (5, 6)), rng.uniform(0.0, 30.0, (5, 6))
    ke = rng.uniform(0.0, 40.0, (5, 6)) * (rng.uniform(size=(5, 1)) < 0.5)  # some without Ke
    kc[1], kp[1], ke[1] = kc[0], kp[0], ke[0]  # a duplicate
    kc[2, 3:] = kp[2, 3:] = ke[2, 3:] = 0.0  # a block without feedback
    batch = Gains(kc, ke, rng.uniform(0.0, 1000.0, (5, 6)), kp)
    configs = configurations(model, gain_margin=2.0)
    radii = spectral_radii(batch, model, configs)
    limits = CertificateLimits()
    for m in range(5):
        np.testing.assert_allclose(
            radii[m], spectral_radii(batch.member(m), model, configs), rtol=1e-12, atol=1e-14
        )
        assert proven(batch, model, configs, limits)[m] == certify(batch.member(m), model).proven


@given(
    hnp.arrays(
        float,
        hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=40),
        elements=st.sampled_from([0.0, -0.0, 0.5, 1.0, 2.5]),
    )
)
def test_the_certificates_distinct_rows_are_numpys(keys):
    """Loops are shared by their key rows: the grouping is np.unique(axis=0)'s, up to order,
    and -0.0 is 0.0."""
    first, inverse = _distinct_rows(keys)
    np.testing.assert_array_equal(keys[first][inverse], keys)
    assert np.all(first == np.array([np.flatnonzero(inverse == g).min() for g in inverse[first]]))
    assert first.size == np.unique(keys + 0.0, axis=0).shape[0]
