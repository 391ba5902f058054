"""Tests of the 1 um optical scale model (hybrid_mt_sim.scales)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hybrid_mt_sim.plants import AXIS_NAMES
from hybrid_mt_sim.scales import SCALE_RESOLUTION_MM, OpticalScales, quantise_counts, quantise_mm

RES = SCALE_RESOLUTION_MM
positions_mm = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False, allow_infinity=False)


def assert_exact_multiple(reading, resolution=RES):
    reading = np.asarray(reading)
    counts = np.round(reading / resolution)
    assert np.all(counts == np.trunc(counts))  # integral
    assert np.array_equal(reading, counts * resolution)  # x == k * res, bit for bit


@settings(max_examples=500)
@given(positions_mm)
def test_reading_is_exact_multiple_within_half_count(x):
    r = quantise_mm(x)
    assert_exact_multiple(r)
    assert abs(r - x) <= 0.5 * RES * (1 + 1e-9) + 4 * np.spacing(abs(x) + RES)
    assert r == quantise_counts(x) * RES


@given(positions_mm)
def test_symmetric_for_negative_values(x):
    assert quantise_mm(-x) == -quantise_mm(x)
    assert quantise_counts(-x) == -quantise_counts(x)


@given(positions_mm, st.sampled_from([0.001, 0.0005, 0.01, 0.1]))
def test_other_resolutions(x, res):
    r = quantise_mm(x, resolution_mm=res)
    assert_exact_multiple(r, res)
    assert abs(r - x) <= 0.5 * res * (1 + 1e-9) + 4 * np.spacing(abs(x) + res)


def test_examples_and_ties():
    assert quantise_mm(0.0004) == 0.0
    assert quantise_mm(0.0006) == 1 * RES
    assert quantise_mm(-0.0006) == -1 * RES
    assert quantise_mm(283.0004999) == 283000 * RES
    assert quantise_counts(283.0006) == 283001
    # exact ties on the quotient go to the even count
    assert quantise_counts(2.5, resolution_mm=1.0) == 2
    assert quantise_counts(3.5, resolution_mm=1.0) == 4
    assert quantise_counts(-2.5, resolution_mm=1.0) == -2
    assert quantise_counts(np.array([[0.0011, -0.0011]])).dtype == np.int64


def test_invalid_inputs():
    with pytest.raises(ValueError, match="resolution_mm"):
        quantise_mm(1.0, resolution_mm=0.0)
    with pytest.raises(ValueError, match="finite"):
        quantise_counts(np.nan)
    assert np.isnan(quantise_mm(np.nan))


@given(hnp.arrays(np.float64, (3, 8), elements=st.floats(-30.0, 30.0)))
def test_optical_scales_add_offsets_and_quantise(displacement):
    legs = [283.0, 283.0004, 282.9996, 270.25, 295.5, 283.0]
    scales = OpticalScales.for_machine(legs, base_home_mm=(0.0, 0.0))
    reading = scales.read_mm(displacement)
    offsets = np.array(legs + [0.0, 0.0])
    assert reading.shape == (3, 8)
    assert_exact_multiple(reading)
    assert np.all(np.abs(reading - (displacement + offsets)) <= 0.5 * RES * (1 + 1e-9) + 1e-12)
    assert np.array_equal(scales.read_counts(displacement) * RES, reading)


def test_optical_scales_at_rest_and_validation():
    scales = OpticalScales.for_machine([283.0] * 6)
    assert scales.axis_names == AXIS_NAMES
    rest = scales.read_mm(np.zeros((1, 8)))
    assert np.array_equal(rest, np.array([[283000 * RES] * 6 + [0.0, 0.0]]))
    with pytest.raises(ValueError):
        OpticalScales.for_machine([283.0] * 5)
    with pytest.raises(ValueError):
        OpticalScales(np.zeros(7))
    with pytest.raises(ValueError, match="axis"):
        scales.read_mm(np.zeros((1, 6)))
    with pytest.raises(ValueError, match="resolution_mm"):
        OpticalScales(np.zeros(8), resolution_mm=-1.0)
