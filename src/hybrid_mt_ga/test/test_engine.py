"""Tests of the GA engine (Chin & Chen 2007, section 3.1).

Statistical tests use fixed seeds, so they are deterministic (never flaky), and they compare
against the rate the operator is supposed to have, so a wrong operator fails them. Hypothesis
runs derandomised for the same reason.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import settings as hyp_settings
from hypothesis import strategies as st
from scipy import stats

from hybrid_mt_ga import genome, operators
from hybrid_mt_ga.engine import StopReason, run_ga
from hybrid_mt_ga.genome import (
    ALLOCATION_LAYOUT,
    ALLOCATION_SETTINGS,
    GAIN_TUNING_SETTINGS,
    GASettings,
    GenomeLayout,
    VariableSpec,
)
from hybrid_mt_ga.operators import (
    bit_flip_mutation,
    bookkeeping_step,
    cost_to_fitness,
    linear_scaling,
    linear_scaling_coefficients,
    roulette_wheel_selection,
    uniform_crossover,
)

HYP = hyp_settings(max_examples=300, deadline=None, derandomize=True, database=None)
P_MIN = 0.01  # significance level of the statistical tests


def bowl_cost(optimum):
    optimum = np.asarray(optimum, dtype=float)

    def cost(values):
        d = values - optimum
        return np.einsum("ij,ij->i", d, d)

    return cost


# --------------------------------------------------------------------------------------------
# Settings and presets (Tables 2, 4, 6, 8)
# --------------------------------------------------------------------------------------------


def test_defaults_are_tables_2_4_6():
    s = GASettings()
    assert (s.population, s.generations, s.pc, s.pm) == (40, 60, 0.85, 0.006)
    assert s.scaling_c == 2.0 and s.elitism == 0 and s.target_cost is None
    assert GAIN_TUNING_SETTINGS == s
    assert genome.PAPER_GAIN_BITS == 20


def test_allocation_preset_is_table_8():
    s = ALLOCATION_SETTINGS
    assert (s.population, s.generations, s.pc, s.pm, s.elitism) == (20, 10, 0.85, 0.006, 0)
    assert ALLOCATION_LAYOUT.names == ("mu_x", "mu_y")
    assert ALLOCATION_LAYOUT.bits == (10, 10)
    np.testing.assert_array_equal(ALLOCATION_LAYOUT.lower, [0.0, 0.0])
    np.testing.assert_array_equal(ALLOCATION_LAYOUT.upper, [1.0, 1.0])


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(population=1),
        dict(population=4.0),
        dict(generations=0),
        dict(pc=1.5),
        dict(pm=-0.1),
        dict(scaling_c=1.0),
        dict(scaling_c=0.5),
        dict(elitism=40),
        dict(elitism=-1),
        dict(fitness="log"),
        dict(fitness=3),
        dict(fitness_eps=0.0),
        dict(target_cost=math.nan),
    ],
)
def test_settings_validation(kwargs):
    with pytest.raises(ValueError):
        GASettings(**kwargs)


@pytest.mark.parametrize(
    "args",
    [
        ("k", 0, 0.0, 1.0),
        ("k", 41, 0.0, 1.0),
        ("k", 10, 1.0, 1.0),
        ("k", 10, 2.0, 1.0),
        ("k", 10, 0.0, math.inf),
        ("", 10, 0.0, 1.0),
        ("k", 10, -1e308, 1e308),
        ("k", 30, 8.0, 8.000001),  # lattice finer than float64 around 8
        ("k", 2.5, 0.0, 1.0),
    ],
)
def test_variable_spec_validation(args):
    with pytest.raises(ValueError):
        VariableSpec(*args)


def test_layout_rejects_duplicate_names():
    with pytest.raises(ValueError):
        GenomeLayout([VariableSpec("a", 4, 0, 1), VariableSpec("a", 4, 0, 1)])


# --------------------------------------------------------------------------------------------
# (1) Encoding, (3) decoding
# --------------------------------------------------------------------------------------------


def test_decoding_formula_and_msb_first():
    layout = GenomeLayout([VariableSpec("ke", 4, 0.0, 5.0), VariableSpec("kv", 3, 0.0, 2000.0)])
    assert layout.slices == (slice(0, 4), slice(4, 7))
    genes = np.array(
        [
            [1, 0, 0, 0, 0, 0, 1],  # b = 8, 1
            [0, 0, 0, 1, 1, 0, 0],  # b = 1, 4
            [1, 1, 1, 1, 1, 1, 1],
        ],
        dtype=bool,
    )
    np.testing.assert_array_equal(layout.decode_integers(genes), [[8, 1], [1, 4], [15, 7]])
    expected = np.array([[5.0 * 8 / 15, 2000.0 / 7], [5.0 / 15, 2000.0 * 4 / 7], [5.0, 2000.0]])
    np.testing.assert_allclose(layout.decode(genes), expected, rtol=1e-15)
    # A single chromosome decodes to a vector; 0/1 integer arrays are accepted.
    np.testing.assert_allclose(layout.decode(genes[0].astype(np.uint8)), expected[0], rtol=1e-15)
    with pytest.raises(ValueError):
        layout.decode(np.full(7, 2))
    with pytest.raises(ValueError):
        layout.decode(np.zeros((2, 6), dtype=bool))


def test_decoding_is_strictly_increasing_over_all_codes():
    layout = GenomeLayout([VariableSpec("mu", 10, 0.0, 1.0)])
    codes = np.arange(1024)
    genes = ((codes[:, None] >> np.arange(9, -1, -1)) & 1).astype(bool)
    values = layout.decode(genes)[:, 0]
    assert values[0] == 0.0 and values[-1] == 1.0
    assert np.all(np.diff(values) > 0.0)
    np.testing.assert_allclose(values, codes / 1023.0, rtol=0, atol=1e-15)


ranges = (
    st.tuples(
        st.floats(-1e4, 1e4, allow_nan=False, allow_subnormal=False),
        st.floats(1e-6, 1e5, allow_nan=False, allow_subnormal=False),
    )
    .map(lambda t: (t[0], t[0] + t[1]))
    .filter(lambda t: t[1] > t[0])
)


def spec_or_skip(bits, lower, upper):
    """VariableSpec, or None where the lattice is finer than float64 (rejected by design)."""
    step = (upper - lower) / (2**bits - 1)
    if step < genome.MIN_STEP_IN_ULPS * np.spacing(max(abs(lower), abs(upper))):
        with pytest.raises(ValueError):
            VariableSpec("p", bits, lower, upper)
        return None
    return VariableSpec("p", bits, lower, upper)


@HYP
@given(rng_=ranges, bits=st.integers(1, genome.MAX_BITS_PER_VARIABLE))
def test_decoding_hits_both_range_ends_exactly(rng_, bits):
    lower, upper = rng_
    spec = spec_or_skip(bits, lower, upper)
    if spec is None:
        return
    layout = GenomeLayout([spec, VariableSpec("q", 3, 0.1, 0.3)])
    zeros = np.zeros(layout.total_bits, dtype=bool)
    ones = np.ones(layout.total_bits, dtype=bool)
    assert layout.decode(zeros).tolist() == [lower, 0.1]
    assert layout.decode(ones).tolist() == [upper, 0.3]


def test_paper_ranges_need_no_end_fix():
    # Tables 2-8 ranges (and an awkward one) decode with the nudged step alone.
    layout = GenomeLayout(
        [
            VariableSpec("ke", 20, 0.0, 5.0),
            VariableSpec("kv", 20, 0.0, 2000.0),
            VariableSpec("kg", 20, 0.0, 100.0),
            VariableSpec("mu", 10, 0.0, 1.0),
            VariableSpec("q", 20, 0.1, 0.3),
        ]
    )
    assert layout._end_fix == ()
    np.testing.assert_allclose(layout.step, layout.span / layout.max_code, rtol=1e-14)


def test_decoding_end_fix_path():
    # fl(-1 + fl(step * M)) can never be 1e-20: this range takes the explicit end fix.
    layout = GenomeLayout([VariableSpec("p", 10, -1.0, 1e-20)])
    assert layout._end_fix == (0,)
    assert layout.decode(np.ones(10, dtype=bool))[0] == 1e-20
    assert layout.decode(np.zeros(10, dtype=bool))[0] == -1.0
    genes = np.random.default_rng(0).random((500, 10)) < 0.5
    values = layout.decode(genes)
    assert np.all((values >= -1.0) & (values <= 1e-20))


@HYP
@given(
    rng_=ranges, bits=st.integers(1, genome.MAX_BITS_PER_VARIABLE), seed=st.integers(0, 2**32 - 1)
)
def test_encode_decode_round_trip_on_the_lattice(rng_, bits, seed):
    lower, upper = rng_
    spec = spec_or_skip(bits, lower, upper)
    if spec is None:
        return
    layout = GenomeLayout([spec, VariableSpec("q", 7, -3.0, 2.0)])
    genes = np.random.default_rng(seed).random((16, layout.total_bits)) < 0.5
    values = layout.decode(genes)
    assert np.all((values >= layout.lower) & (values <= layout.upper))
    np.testing.assert_array_equal(layout.encode(values), genes)
    np.testing.assert_array_equal(layout.decode(layout.encode(values)), values)


def test_encode_picks_nearest_lattice_point_and_clips():
    layout = GenomeLayout([VariableSpec("p", 4, 0.0, 15.0)])  # lattice step 1
    np.testing.assert_array_equal(
        layout.decode_integers(layout.encode([[6.4], [6.6], [-3.0], [99.0]])),
        [[6], [7], [0], [15]],
    )
    with pytest.raises(ValueError):
        layout.encode([math.nan])


# --------------------------------------------------------------------------------------------
# (4) Fitness
# --------------------------------------------------------------------------------------------


def test_inverse_fitness_and_non_finite_costs_get_zero():
    costs = np.array([0.0, 1.0, 3.0, math.nan, math.inf, -math.inf])
    f = cost_to_fitness(costs, "inverse", eps=1e-12)
    np.testing.assert_allclose(f[:3], [1e12, 1.0 / (1.0 + 1e-12), 1.0 / (3.0 + 1e-12)])
    np.testing.assert_array_equal(f[3:], 0.0)
    with pytest.raises(ValueError):
        cost_to_fitness([1.0, -0.5], "inverse")


def test_offset_fitness():
    costs = np.array([2.0, -1.0, 5.0, math.nan])
    np.testing.assert_array_equal(cost_to_fitness(costs, "offset"), [3.0, 6.0, 0.0, 0.0])
    np.testing.assert_array_equal(cost_to_fitness([math.nan, math.inf], "offset"), [0.0, 0.0])


def test_callable_fitness():
    f = cost_to_fitness([1.0, 4.0, math.nan], lambda c: np.exp(-c))
    np.testing.assert_allclose(f, [math.exp(-1.0), math.exp(-4.0), 0.0])
    with pytest.raises(ValueError):
        cost_to_fitness([1.0, 2.0], lambda c: -c)


# --------------------------------------------------------------------------------------------
# (5) Fitness scaling
# --------------------------------------------------------------------------------------------


def test_scaling_worked_examples():
    # Normal case: f = [3, 3, 6], f_avg = 4, C = 2: a = 2, b = -4 -> [2, 2, 8].
    a, b, case = linear_scaling_coefficients([3.0, 3.0, 6.0], 2.0)
    assert case == "normal"
    assert (a, b) == pytest.approx((2.0, -4.0))
    np.testing.assert_allclose(linear_scaling([3.0, 3.0, 6.0], 2.0), [2.0, 2.0, 8.0])
    # Fallback: f = [1, 9, 9, 9], f_avg = 7; C f_avg = 14 would need f'_min < 0.
    a, b, case = linear_scaling_coefficients([1.0, 9.0, 9.0, 9.0], 2.0)
    assert case == "min_to_zero"
    assert (a, b) == pytest.approx((7.0 / 6.0, -7.0 / 6.0))
    np.testing.assert_allclose(linear_scaling([1.0, 9.0, 9.0, 9.0]), [0.0, 28 / 3, 28 / 3, 28 / 3])
    # Equal fitness: identity.
    assert linear_scaling_coefficients([0.1] * 7, 2.0) == (1.0, 0.0, "equal")
    assert linear_scaling_coefficients([0.0] * 3, 2.0) == (1.0, 0.0, "equal")
    np.testing.assert_array_equal(linear_scaling([0.1] * 7), [0.1] * 7)


fitness_vectors = st.lists(
    st.floats(0.0, 1e6, allow_nan=False, allow_subnormal=False), min_size=2, max_size=60
).map(np.array)


@HYP
@given(f=fitness_vectors, c=st.floats(1.2, 2.0))
def test_scaling_properties(f, c):
    a, b, case = linear_scaling_coefficients(f, c)
    fs = linear_scaling(f, c)
    f_avg, f_max = f.mean(), f.max()
    tol = 1e-9 * max(f_max, 1e-300)
    assert np.all(fs >= 0.0)
    if case == "equal":
        assert (a, b) == (1.0, 0.0)
        assert f_max - f.min() <= 1e-12 * f_max
        np.testing.assert_array_equal(fs, f)
        return
    assert a > 0.0
    # f'_avg = f_avg in both cases (the paper's condition)
    assert abs(fs.mean() - f_avg) <= tol
    # order is kept: the scaling is an increasing linear map
    order = np.argsort(f, kind="stable")
    assert np.all(np.diff(fs[order]) >= -tol)
    np.testing.assert_allclose(fs, np.maximum(a * f + b, 0.0), rtol=1e-9, atol=tol)
    if case == "normal":
        assert f.min() > (c * f_avg - f_max) / (c - 1.0) - tol
        assert abs(fs.max() - c * f_avg) <= tol  # f'_max = C f'_avg
    else:
        assert case == "min_to_zero"
        assert fs.min() == 0.0  # f'_min = 0 exactly
        assert fs.max() <= c * f_avg + tol  # C f_avg was out of reach


def test_scaling_rejects_bad_input():
    with pytest.raises(ValueError):
        linear_scaling([1.0, -1.0])
    with pytest.raises(ValueError):
        linear_scaling([1.0, math.nan])
    with pytest.raises(ValueError):
        linear_scaling([1.0, 2.0], c=1.0)


# --------------------------------------------------------------------------------------------
# (6) Reproduction: roulette wheel
# --------------------------------------------------------------------------------------------


def test_roulette_frequencies_proportional_to_fitness():
    fitness = np.array([0.0, 1.0, 2.0, 0.0, 3.0, 4.0, 10.0, 0.5, 0.0])
    n = 200_000
    picks = roulette_wheel_selection(fitness, n, np.random.default_rng(2024))
    counts = np.bincount(picks, minlength=fitness.size)
    assert counts[fitness == 0.0].sum() == 0  # zero fitness: never picked
    positive = fitness > 0.0
    expected = n * fitness[positive] / fitness.sum()
    assert stats.chisquare(counts[positive], expected).pvalue > P_MIN
    # the same draws would fail a "uniform" hypothesis, so the test has power
    assert stats.chisquare(counts[positive]).pvalue < 1e-6


def test_roulette_all_zero_is_uniform():
    picks = roulette_wheel_selection(np.zeros(8), 80_000, np.random.default_rng(7))
    counts = np.bincount(picks, minlength=8)
    assert stats.chisquare(counts).pvalue > P_MIN


def test_roulette_interval_rule():
    # q = [0.1, 0.3, 0.3, 0.6, 1.0]: pick i with q_{i-1} <= r < q_i
    f = np.array([1.0, 2.0, 0.0, 3.0, 4.0])
    r = np.array([0.0, 0.0999, 0.1, 0.2999, 0.3, 0.5999, 0.6, 0.9999999])
    np.testing.assert_array_equal(operators._roulette(f, r), [0, 0, 1, 1, 3, 3, 4, 4])
    # trailing zero-fitness strings are unreachable even if round-off gave r >= q_last
    f = np.array([1.0, 3.0, 0.0, 0.0])
    np.testing.assert_array_equal(
        operators._roulette(f, np.array([0.0, 0.5, 1.0, 1.5])), [0, 1, 1, 1]
    )
    # a leading zero-fitness string as well
    f = np.array([0.0, 1.0])
    np.testing.assert_array_equal(operators._roulette(f, np.array([0.0, 0.5])), [1, 1])


def test_roulette_rejects_negative_fitness():
    with pytest.raises(ValueError):
        roulette_wheel_selection([1.0, -1.0], 3, np.random.default_rng(0))


# --------------------------------------------------------------------------------------------
# (7) Uniform crossover
# --------------------------------------------------------------------------------------------


def test_uniform_crossover_pair_rate_and_bit_rate():
    n_pairs, bits, pc = 4000, 60, 0.85
    pool = np.zeros((2 * n_pairs, bits), dtype=bool)
    pool[1::2] = True  # complementary parents: every exchanged bit is visible
    children = uniform_crossover(pool, pc, np.random.default_rng(2024))
    swapped = children[0::2]  # ones in the first child = bits taken from the mate
    crossed = swapped.any(axis=1)  # (a crossing pair with an all-zero mask: p = 2^-60)
    assert stats.binomtest(int(crossed.sum()), n_pairs, pc).pvalue > P_MIN
    assert (
        stats.binomtest(int(swapped[crossed].sum()), int(crossed.sum()) * bits, 0.5).pvalue > P_MIN
    )
    # each position is swapped at rate 0.5 too (no positional bias in the mask)
    per_position = swapped[crossed].sum(axis=0)
    assert stats.chisquare(per_position).pvalue > P_MIN
    # a pair that does not cross is returned unchanged
    np.testing.assert_array_equal(children[0::2][~crossed], pool[0::2][~crossed])
    np.testing.assert_array_equal(children[1::2][~crossed], pool[1::2][~crossed])
    # the input pool is not modified
    assert not pool[0::2].any() and pool[1::2].all()


def test_uniform_crossover_bits_only_move_within_pairs():
    rng = np.random.default_rng(99)
    pool = rng.random((301, 45)) < 0.5  # odd: the last string has no mate
    children = uniform_crossover(pool, 1.0, rng)
    p0, p1 = pool[0:300:2], pool[1:300:2]
    c0, c1 = children[0:300:2], children[1:300:2]
    # the multiset {bit of parent 1, bit of parent 2} at each position is preserved ...
    np.testing.assert_array_equal(c0.astype(int) + c1, p0.astype(int) + p1)
    # ... and each child bit comes from one of its own two parents at that position
    assert np.all((c0 == p0) | (c0 == p1))
    assert np.all((c0 == p0) == (c1 == p1))
    np.testing.assert_array_equal(children[300], pool[300])  # odd one passes through


def test_uniform_crossover_rate_zero_is_identity():
    pool = np.random.default_rng(3).random((20, 30)) < 0.5
    np.testing.assert_array_equal(uniform_crossover(pool, 0.0, np.random.default_rng(4)), pool)


# --------------------------------------------------------------------------------------------
# (8) Mutation
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("pm", [0.006, 0.05])
def test_mutation_flips_at_rate_pm(pm):
    rng = np.random.default_rng(31415)
    genes = rng.random((2000, 60)) < 0.5
    mutated = bit_flip_mutation(genes, pm, rng)
    flips = mutated ^ genes
    assert stats.binomtest(int(flips.sum()), flips.size, pm).pvalue > P_MIN
    # zeros and ones flip alike
    assert stats.binomtest(int(flips[~genes].sum()), int((~genes).sum()), pm).pvalue > P_MIN


def test_mutation_extremes():
    genes = np.random.default_rng(5).random((10, 20)) < 0.5
    rng = np.random.default_rng(6)
    np.testing.assert_array_equal(bit_flip_mutation(genes, 0.0, rng), genes)
    np.testing.assert_array_equal(bit_flip_mutation(genes, 1.0, rng), ~genes)


# --------------------------------------------------------------------------------------------
# The fused bookkeeping step
# --------------------------------------------------------------------------------------------


class FixedUniforms:
    """Stand-in generator whose random(n) returns a given block (to check the stream layout)."""

    def __init__(self, u):
        self.u = np.asarray(u, dtype=float)

    def random(self, n):
        assert n == self.u.size
        return self.u.copy()


def test_bookkeeping_step_uses_documented_stream_layout():
    pop, bits = 6, 4
    s = GASettings(population=pop, generations=2, pc=0.5, pm=0.3, scaling_c=None)
    genes = np.array(
        [[0, 0, 0, 0], [1, 1, 1, 1], [0, 0, 1, 1], [1, 0, 1, 0], [0, 1, 0, 1], [1, 1, 0, 0]],
        dtype=bool,
    )
    fitness = np.array([1.0, 1.0, 0.0, 1.0, 0.0, 1.0])  # q = .25 .5 .5 .75 .75 1
    spins = [0.9, 0.1, 0.3, 0.6, 0.55, 0.2]  # -> 5, 0, 1, 3, 3, 0
    pair = [0.1, 0.9, 0.4]  # cross, no, cross
    mask = [[0.1, 0.9, 0.9, 0.1], [0.1, 0.1, 0.1, 0.1], [0.6, 0.2, 0.6, 0.6]]
    mut = np.full((pop, bits), 0.99)
    mut[2, 3] = 0.0  # one flip: child 2, last bit
    u = np.concatenate([spins, pair, np.ravel(mask), mut.ravel()])
    out = bookkeeping_step(genes, fitness, FixedUniforms(u), s)
    pool = genes[[5, 0, 1, 3, 3, 0]]
    expected = pool.copy()
    # pair 0 crosses with mask 1 0 0 1; pair 1 does not cross; pair 2 crosses with mask 0 1 0 0
    expected[0] = [0, 1, 0, 0]
    expected[1] = [1, 0, 0, 0]
    expected[4] = [1, 0, 1, 0]
    expected[5] = [0, 0, 0, 0]
    expected[2, 3] ^= True
    np.testing.assert_array_equal(out, expected)


def test_bookkeeping_step_selection_only_and_elitism():
    rng = np.random.default_rng(8)
    layout = GenomeLayout.uniform(("a",), 12, 0.0, 1.0)
    genes = layout.encode(np.linspace(0.0, 1.0, 40)[:, None])  # 40 distinct strings
    fitness = np.linspace(0.0, 2.0, 40)
    s = GASettings(pc=0.0, pm=0.0, scaling_c=None)
    counts = np.zeros(40, dtype=int)
    index = {row.tobytes(): i for i, row in enumerate(genes)}
    for _ in range(500):
        out = bookkeeping_step(genes, fitness, rng, s)
        assert out.shape == genes.shape and out.dtype == bool
        for row in out:
            counts[index[row.tobytes()]] += 1  # with pc = pm = 0 every child is a parent copy
    assert counts[0] == 0
    assert stats.chisquare(counts[1:], counts.sum() * fitness[1:] / fitness.sum()).pvalue > P_MIN
    # elitism: the given elites sit unchanged in the first rows
    s_el = GASettings(elitism=3, pm=0.5)
    out = bookkeeping_step(genes, fitness, rng, s_el, elite=np.array([39, 38, 37]))
    np.testing.assert_array_equal(out[:3], genes[[39, 38, 37]])
    out = bookkeeping_step(genes, fitness, rng, s_el)  # default: highest fitness
    np.testing.assert_array_equal(out[:3], genes[[39, 38, 37]])


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_bookkeeping_step_rejects_bad_fitness(bad):
    genes = np.zeros((40, 60), dtype=bool)
    fitness = np.ones(40)
    fitness[7] = bad
    with pytest.raises(ValueError):
        bookkeeping_step(genes, fitness, np.random.default_rng(0))
    with pytest.raises(ValueError):
        bookkeeping_step(genes[:39], fitness[:39], np.random.default_rng(0))  # not population


def test_bookkeeping_step_mutation_rate_when_all_equal():
    genes = np.zeros((40, 60), dtype=bool)
    rng = np.random.default_rng(77)
    flips = sum(int(bookkeeping_step(genes, np.ones(40), rng).sum()) for _ in range(300))
    assert stats.binomtest(flips, 300 * 40 * 60, 0.006).pvalue > P_MIN


# --------------------------------------------------------------------------------------------
# run_ga
# --------------------------------------------------------------------------------------------

BOWL_LAYOUT = GenomeLayout.uniform(("x", "y"), 20, -5.0, 5.0)
BOWL_OPT = np.array([1.234, -2.5])


def history_signature(result):
    return [
        (
            h.generation,
            h.best_cost,
            h.mean_cost,
            h.n_finite,
            h.best_values.tobytes(),
            h.best_genes.tobytes(),
            h.best_cost_so_far,
            h.evaluations,
        )
        for h in result.history
    ]


def test_seeded_run_is_bit_identical_and_seeds_differ():
    cost = bowl_cost(BOWL_OPT)
    s = GASettings(seed=11)
    r1, r2 = run_ga(cost, BOWL_LAYOUT, s), run_ga(cost, BOWL_LAYOUT, s)
    assert history_signature(r1) == history_signature(r2)
    assert r1.best_genes.tobytes() == r2.best_genes.tobytes()
    assert r1.best_cost == r2.best_cost
    np.testing.assert_array_equal(r1.final_genes, r2.final_genes)
    # an explicit generator of the same seed is the same run
    r3 = run_ga(cost, BOWL_LAYOUT, s, rng=np.random.default_rng(11))
    assert history_signature(r3) == history_signature(r1)
    r4 = run_ga(cost, BOWL_LAYOUT, dataclasses.replace(s, seed=12))
    assert not np.array_equal(r4.final_genes, r1.final_genes)
    assert history_signature(r4) != history_signature(r1)


def test_run_bookkeeping_fields():
    calls = []

    def cost(values):
        calls.append(values.shape)
        return bowl_cost(BOWL_OPT)(values)

    r = run_ga(cost, BOWL_LAYOUT, GASettings(generations=7, population=12, seed=3))
    assert calls == [(12, 2)] * 7  # whole-population calls, one per generation
    assert r.stop_reason is StopReason.MAX_GENERATIONS
    assert r.generations == 7 and r.evaluations == 84 and len(r.history) == 7
    assert [h.generation for h in r.history] == list(range(7))
    assert [h.evaluations for h in r.history] == [12 * (g + 1) for g in range(7)]
    # the best ever is reported (no elitism needed) and is consistent with the history
    assert r.best_cost == min(h.best_cost for h in r.history)
    assert r.history[r.best_generation].best_cost == r.best_cost
    np.testing.assert_array_equal(BOWL_LAYOUT.decode(r.best_genes), r.best_values)
    assert r.best_cost == pytest.approx(float(np.sum((r.best_values - BOWL_OPT) ** 2)))
    assert list(r.best_dict()) == ["x", "y"]
    np.testing.assert_array_equal(r.best_costs, [h.best_cost for h in r.history])
    np.testing.assert_array_equal(r.mean_costs, [h.mean_cost for h in r.history])
    so_far = [h.best_cost_so_far for h in r.history]
    assert so_far == sorted(so_far, reverse=True)
    assert r.final_genes.shape == (12, 40) and r.wall_time > 0.0


def test_ga_optimises_a_quadratic_bowl():
    cost = bowl_cost(BOWL_OPT)
    ga_best, random_best = [], []
    for seed in range(5):
        r = run_ga(cost, BOWL_LAYOUT, GASettings(seed=seed))  # paper-exact: no elitism
        assert np.max(np.abs(r.best_values - BOWL_OPT)) < 0.05
        ga_best.append(r.best_cost)
        # random search with the same budget (2400 evaluations)
        samples = np.random.default_rng(seed).uniform(-5.0, 5.0, (2400, 2))
        random_best.append(cost(samples).min())
    assert np.median(ga_best) < 1e-3
    assert np.median(ga_best) < 0.1 * np.median(random_best)


def test_ga_allocation_shape_finds_the_optimum_region():
    cost = bowl_cost([0.7, 0.4])
    for seed in range(5):
        r = run_ga(cost, ALLOCATION_LAYOUT, dataclasses.replace(ALLOCATION_SETTINGS, seed=seed))
        assert r.evaluations == 200
        assert np.max(np.abs(r.best_values - [0.7, 0.4])) < 0.1


def test_elitism_keeps_generation_best_monotone():
    cost = bowl_cost(BOWL_OPT)
    for seed in range(3):
        r = run_ga(cost, BOWL_LAYOUT, GASettings(elitism=1, seed=seed))
        best = [h.best_cost for h in r.history]
        assert all(b1 <= b0 for b0, b1 in zip(best, best[1:]))
        assert r.best_cost == best[-1]
    # without elitism the generation best is not monotone for these seeds (the option matters)
    best = [h.best_cost for h in run_ga(cost, BOWL_LAYOUT, GASettings(seed=0)).history]
    assert any(b1 > b0 for b0, b1 in zip(best, best[1:]))


def test_non_finite_costs_get_worst_fitness_and_never_crash():
    base = bowl_cost(BOWL_OPT)

    def diverging(values):
        c = base(values)
        bad = values[:, 0] > 0.0  # half the box "diverges"
        c[bad] = np.where(values[bad, 1] > 0.0, np.nan, np.inf)
        return c

    r = run_ga(diverging, BOWL_LAYOUT, GASettings(seed=4, generations=30))
    assert math.isfinite(r.best_cost) and r.best_values[0] <= 0.0
    assert all(h.n_finite <= 40 for h in r.history)
    assert any(h.n_finite < 40 for h in r.history)
    assert all(math.isfinite(h.mean_cost) for h in r.history if h.n_finite)
    # a population that diverges entirely keeps going and reports it
    r = run_ga(
        lambda v: np.full(len(v), np.nan),
        BOWL_LAYOUT,
        GASettings(seed=4, generations=5, elitism=2),
    )
    assert r.best_cost == math.inf and r.generations == 5
    assert all(h.n_finite == 0 and math.isnan(h.mean_cost) for h in r.history)
    np.testing.assert_array_equal(r.best_values, r.history[0].best_values)
    # -inf is a failure too, not a perfect score
    r = run_ga(
        lambda v: np.where(v[:, 0] > 0, -np.inf, base(v)),
        BOWL_LAYOUT,
        GASettings(seed=1, generations=5, fitness="offset"),
    )
    assert math.isfinite(r.best_cost)


def test_negative_cost_needs_offset_fitness():
    def cost(values):
        return bowl_cost(BOWL_OPT)(values) - 100.0

    with pytest.raises(ValueError):
        run_ga(cost, BOWL_LAYOUT, GASettings(seed=0, generations=3))
    r = run_ga(cost, BOWL_LAYOUT, GASettings(seed=0, fitness="offset"))
    assert r.best_cost < -99.99


def test_cost_shape_is_checked():
    with pytest.raises(ValueError):
        run_ga(lambda v: np.zeros(3), BOWL_LAYOUT, GASettings(generations=2))
    # [population, 1] is accepted as [population]
    r = run_ga(lambda v: bowl_cost(BOWL_OPT)(v)[:, None], BOWL_LAYOUT, GASettings(generations=2))
    assert r.generations == 2


def test_early_stop_on_target():
    cost = bowl_cost(BOWL_OPT)
    r = run_ga(cost, BOWL_LAYOUT, GASettings(seed=0, target_cost=1e-2))
    assert r.stop_reason is StopReason.TARGET_REACHED
    assert r.best_cost <= 1e-2
    assert r.generations < 60 and r.evaluations == 40 * r.generations
    assert all(h.best_cost_so_far > 1e-2 for h in r.history[:-1])


def test_callback_cancels_and_sees_every_generation():
    seen = []

    def callback(generation, record):
        seen.append((generation, record.generation, record.best_cost_so_far))
        return False if generation == 3 else None  # None continues

    r = run_ga(bowl_cost(BOWL_OPT), BOWL_LAYOUT, GASettings(seed=0), callback=callback)
    assert r.stop_reason is StopReason.CANCELLED
    assert r.generations == 4 and r.evaluations == 160
    assert [s[0] for s in seen] == [0, 1, 2, 3] and all(s[0] == s[1] for s in seen)
    # a callback that always continues changes nothing
    r_full = run_ga(
        bowl_cost(BOWL_OPT), BOWL_LAYOUT, GASettings(seed=0), callback=lambda g, rec: True
    )
    r_none = run_ga(bowl_cost(BOWL_OPT), BOWL_LAYOUT, GASettings(seed=0))
    assert history_signature(r_full) == history_signature(r_none)
    assert r_full.stop_reason is StopReason.MAX_GENERATIONS


# ------------------------------------------------------------------------------------------
# The compiled operator cores reproduce numpy's arithmetic bit for bit
# ------------------------------------------------------------------------------------------


@HYP
@given(n=st.integers(1, 2000), seed=st.integers(0, 2**32 - 1), spread=st.floats(0.0, 12.0))
def test_pairwise_sum_is_numpys_add_reduce_bit_for_bit(n, seed, spread):
    rng = np.random.default_rng(seed)
    a = rng.random(n) * 10.0 ** rng.uniform(-spread, spread, n)
    assert operators._pairwise_sum(a) == np.add.reduce(a)


def _numpy_scaled(f: np.ndarray, c: float) -> np.ndarray:
    """Goldberg's scaling written with numpy reductions (the engine's earlier implementation)."""
    f_max, f_min, f_avg = np.max(f), np.min(f), np.add.reduce(f) / f.size
    d = f_max - f_avg
    if d <= operators._SCALING_REL_TOL * abs(f_max):
        return f
    if f_min > (c * f_avg - f_max) / (c - 1.0):
        a = (c - 1.0) * f_avg / d
        b = f_avg * (f_max - c * f_avg) / d
        return np.maximum(f * a + b, 0.0) if a * f_min + b < 0.0 else f * a + b
    d = f_avg - f_min
    if not d > 0.0:
        return f
    return (f - f_min) * (f_avg / d)


@HYP
@given(
    n=st.integers(2, 300),
    seed=st.integers(0, 2**32 - 1),
    c=st.floats(1.01, 10.0),
    ties=st.booleans(),
)
def test_compiled_scaling_is_the_numpy_expression_bit_for_bit(n, seed, c, ties):
    rng = np.random.default_rng(seed)
    f = rng.random(n) ** 3
    if ties:
        f[: n // 2] = f[0]
    np.testing.assert_array_equal(operators._scale(f, c), _numpy_scaled(f, c))


@HYP
@given(n=st.integers(1, 60), seed=st.integers(0, 2**32 - 1), zeros=st.integers(0, 60))
def test_compiled_roulette_is_numpys_searchsorted(n, seed, zeros):
    rng = np.random.default_rng(seed)
    f = rng.random(n)
    f[rng.permutation(n)[: min(zeros, n)]] = 0.0
    r = rng.random(200)
    picks = operators._roulette(f, r)
    cum = f.cumsum()
    if cum[-1] > 0.0:
        q = cum / cum[-1]
        last = n - 1 if f[-1] > 0.0 else int(q.argmax())
        expected = q[:last].searchsorted(r, side="right")
    else:
        expected = np.minimum((r * n).astype(np.intp), n - 1)
    np.testing.assert_array_equal(picks, expected)
