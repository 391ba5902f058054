"""The RS274/NGC part-program interpreter: hand-computed geometry, the refusal table, and
properties of arcs and of whole programs (ROS-free, fast)."""

from __future__ import annotations

import math
import pickle
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hybrid_mt_control.part_program import (
    PROGRAM_SUFFIXES,
    Move,
    Program,
    ProgramError,
    is_program_path,
    load_program,
    parse_program,
)
from hybrid_mt_control.trajectories import TrajectoryError

S2 = math.sqrt(0.5)
PROPERTY = settings(database=None, deadline=None, derandomize=True, max_examples=150)


def moves(text: str, **kwargs) -> tuple[Move, ...]:
    return parse_program(text, **kwargs).moves


def close(a, b, tol: float = 1e-9) -> None:
    np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=0, atol=tol)


def num(v: float) -> str:
    """A number as a program writes it (fixed point: the language has no exponent)."""
    return f"{v:.9f}"


# -- hand-computed geometry ------------------------------------------------------------------


def test_g17_arcs_with_ij_both_directions():
    ccw, cw = moves("G0 X10\nG3 X0 Y10 I-10 J0 F600\nG2 X10 Y0 I0 J-10\nM2")[1:]
    close(ccw.center, [0, 0, 0])
    assert ccw.kind == "arc" and ccw.plane == 2 and ccw.line == 2
    assert ccw.sweep_rad == pytest.approx(math.pi / 2)
    close(ccw.point(np.array([0.5]))[0], [10 * S2, 10 * S2, 0, 0, 0])
    assert ccw.feed_mm_s == pytest.approx(10.0)
    assert ccw.length_mm == pytest.approx(5 * math.pi)
    close(cw.center, [0, 0, 0])
    assert cw.sweep_rad == pytest.approx(-math.pi / 2)
    close(cw.point(np.array([0.5]))[0], [10 * S2, 10 * S2, 0, 0, 0])


def test_g17_clockwise_below_the_x_axis():
    (arc,) = moves("G0 X10\nG2 X0 Y-10 I-10 F60\nM2")[1:]
    assert arc.sweep_rad == pytest.approx(-math.pi / 2)
    close(arc.point(np.array([0.5]))[0], [10 * S2, -10 * S2, 0, 0, 0])


def test_g18_arcs_ccw_from_z_toward_x():
    # G18: in-plane axes (Z, X), normal +Y; G3 turns from +Z toward +X.
    (ccw,) = moves("G0 Z10\nG18 G3 X10 Z0 K-10 F60\nM2")[1:]
    close(ccw.center, [0, 0, 0])
    assert ccw.plane == 1 and ccw.sweep_rad == pytest.approx(math.pi / 2)
    close(ccw.point(np.array([0.5]))[0], [10 * S2, 0, 10 * S2, 0, 0])
    (cw,) = moves("G0 X10\nG18 G2 X0 Z10 I-10 F60\nM2")[1:]
    assert cw.sweep_rad == pytest.approx(-math.pi / 2)
    close(cw.point(np.array([0.5]))[0], [10 * S2, 0, 10 * S2, 0, 0])
    # the long way round: G3 from +X to +Z is 270 degrees, through -Z and -X
    (long,) = moves("G0 X10\nG18 G3 X0 Z10 I-10 F60\nM2")[1:]
    assert long.sweep_rad == pytest.approx(1.5 * math.pi)
    close(long.point(np.array([1 / 3]))[0], [0, 0, -10, 0, 0])


def test_g19_arc_ccw_from_y_toward_z_with_helix():
    (arc,) = moves("G0 Y10\nG19 G3 Y0 Z10 X4 J-10 F60\nM2")[1:]
    close(arc.center, [0, 0, 0])
    assert arc.plane == 0 and arc.sweep_rad == pytest.approx(math.pi / 2)
    # x is normal to the plane: it moves linearly (helix)
    close(arc.point(np.array([0.5]))[0], [2, 10 * S2, 10 * S2, 0, 0])
    assert arc.length_mm == pytest.approx(math.hypot(5 * math.pi, 4))


def test_full_circle_with_ij_and_helix():
    # G0 X0 Y0 goes nowhere: no move
    (arc,) = moves("G0 X0 Y0\nG2 X0 Y0 Z5 I5 F100\nM2")
    close(arc.center, [5, 0, 0])
    assert arc.sweep_rad == pytest.approx(-2 * math.pi)
    close(arc.point(np.array([0.25, 0.5]))[:, :3], [[5, 5, 1.25], [10, 0, 2.5]])
    assert arc.length_mm == pytest.approx(math.hypot(10 * math.pi, 5))


@pytest.mark.parametrize(
    "code, r, center_y, minor",
    [
        ("G3", 10, 5 * math.sqrt(3), True),
        ("G3", -10, -5 * math.sqrt(3), False),
        ("G2", 10, -5 * math.sqrt(3), True),
        ("G2", -10, 5 * math.sqrt(3), False),
    ],
)
def test_r_form_minor_and_major(code, r, center_y, minor):
    (arc,) = moves(f"G1 X0 F100\n{code} X10 Y0 R{r}\nM2")
    close(arc.center, [5, center_y, 0])
    assert (abs(arc.sweep_rad) < math.pi) == minor
    assert abs(arc.sweep_rad) == pytest.approx(math.pi / 3 if minor else 5 * math.pi / 3)
    assert math.copysign(1, arc.sweep_rad) == (1 if code == "G3" else -1)


def test_r_form_half_circle():
    (arc,) = moves("G3 X10 R5 F100\nM2")
    close(arc.center, [5, 0, 0])
    assert arc.sweep_rad == pytest.approx(math.pi)
    close(arc.point(np.array([0.5]))[0], [5, -5, 0, 0, 0])


def test_incremental_mode_accumulates():
    ms = moves("G91 G1 X10 F100\nX10\nY5 A10\nA10\nG90 X0\nM2")
    close([m.end[:2] for m in ms], [[10, 0], [20, 0], [20, 5], [20, 5], [0, 5]])
    close([m.end[3] for m in ms], np.radians([0, 0, 10, 20, 20]))


def test_incremental_arc_end_and_absolute_ijk():
    (_, arc) = moves("G0 X10 Y10\nG91 G3 X-10 Y10 I-10 F60\nM2")
    close(arc.end[:2], [0, 20])
    close(arc.center, [0, 10, 0])


def test_inch_units():
    prog = parse_program("G20 G1 X1 F10\nG3 X0 Y1 I-1\nM2")
    line, arc = prog.moves
    close(line.end, [25.4, 0, 0, 0, 0])
    assert line.feed_mm_s == pytest.approx(25.4 * 10 / 60)
    close(arc.end[:2], [0, 25.4])
    close(arc.center, [0, 0, 0])
    assert prog.units == "inch"
    assert parse_program("G20 G0 X1\nG21\nM2").units == "mm"


def test_feed_keeps_its_speed_across_a_unit_change():
    (a, b) = moves("G20 G1 X1 F10\nG21 X50\nM2")
    assert b.feed_mm_s == pytest.approx(a.feed_mm_s)


def test_inch_does_not_scale_angles():
    (m,) = moves("G20 G1 A90 F60\nM2")
    close(m.end, [0, 0, 0, math.pi / 2, 0])


def test_dwell():
    ms = moves("G0 X1\nG4 P2.5\nM2")
    dwell = ms[1]
    assert dwell.kind == "dwell" and dwell.dwell_s == 2.5 and dwell.feed_mm_s == 0.0
    close(dwell.start, [1, 0, 0, 0, 0])
    close(dwell.end, dwell.start)
    close(dwell.point(np.linspace(0, 1, 3)), np.tile(dwell.start, (3, 1)))
    assert dwell.length_mm == 0.0 and dwell.angle_rad == 0.0


def test_angles_in_degrees_and_angular_feed():
    (m,) = moves("G1 A90 B-45 F120\nM2")
    close(m.end, [0, 0, 0, math.pi / 2, -math.pi / 4])
    assert m.angle_rad == pytest.approx(math.hypot(math.pi / 2, math.pi / 4))
    assert m.length_mm == 0.0
    assert m.feed_mm_s == pytest.approx(math.radians(120) / 60)  # deg/min -> rad/s
    (m,) = moves("G1 X10 A90 F120\nM2")
    assert m.feed_mm_s == pytest.approx(2.0)  # x-y-z motion: F is mm/min


def test_datum_shifts_xyz_only():
    ms = moves("G1 X10 Y20 Z30 A10 F60\nG91 X1\nM2", datum_mm=(100.0, -50.0, 250.0))
    close(ms[0].start, [100, -50, 250, 0, 0])
    close(ms[0].end, [110, -30, 280, math.radians(10), 0])
    close(ms[1].end, [111, -30, 280, math.radians(10), 0])
    (_, arc) = moves("G0 X10\nG3 X0 Y10 I-10 F60\nM2", datum_mm=(1.0, 2.0, 3.0))
    close(arc.center, [1, 2, 3])


def test_modal_motion_repeats():
    ms = moves("G1 X1 F100\nY1\nZ1\nG0 X0\nY0\nM2")
    assert [m.kind for m in ms] == ["line", "line", "line", "rapid", "rapid"]
    assert [m.feed_mm_s for m in ms] == pytest.approx([100 / 60] * 3 + [0, 0])
    (a, b) = moves("G0 X10\nG3 X0 Y10 I-10 F60\nX-10 Y0 J-10\nM2")[1:]
    assert a.kind == b.kind == "arc" and b.sweep_rad == pytest.approx(math.pi / 2)


def test_comments_n_words_case_and_delimiters():
    text = (
        "%\n"
        "(a header; with a semicolon)\n"
        "N10 g21 (units) g90 ; absolute (the rest is comment\n"
        "\n"
        "n20 g1 x1 f100 (a) (b)\n"
        "(G1 X99)\n"
        "M2\n"
        "%\n"
    )
    (m,) = moves(text)
    assert m.line == 5
    close(m.end, [1, 0, 0, 0, 0])


def test_whitespace_inside_words():
    (m,) = moves("G 1 X 1 0 . 5 F 1 2 0\t\r\nM 2")
    close(m.end, [10.5, 0, 0, 0, 0])
    assert m.feed_mm_s == pytest.approx(2.0)


def test_m30_stops_reading():
    prog = parse_program("G1 X1 F100\nM30\nQ99 ### (unclosed\nG64\n")
    assert len(prog.moves) == 1


def test_block_going_nowhere_gives_no_move_and_accepted_fixed_state_codes():
    ms = moves("G17 G21 G40 G49 G54 G61 G80 G90 G94\nG0 X1\nG1 X1 F100\nG1 Y1\nM2")
    assert [m.line for m in ms] == [2, 4]


def test_moves_are_frozen_and_point_shapes():
    (m,) = moves("G1 X10 F100\nM2")
    with pytest.raises(ValueError):
        m.start[0] = 5.0
    assert m.point(np.linspace(0, 1, 7)).shape == (7, 5)
    close(m.point(0.25), [2.5, 0, 0, 0, 0])
    assert isinstance(parse_program("G0 X1\nM2"), Program)


def test_load_program_and_paths(tmp_path: Path):
    path = tmp_path / "part.NGC"
    path.write_text("G0 X1\nM2\n")
    prog = load_program(path, datum_mm=(1.0, 0.0, 0.0))
    assert prog.source == str(path)
    close(prog.moves[0].end, [2, 0, 0, 0, 0])
    with pytest.raises(ProgramError) as info:
        load_program(tmp_path / "missing.ngc")
    assert info.value.line == 0 and "cannot be read" in info.value.reason
    assert str(info.value).startswith(f"{tmp_path / 'missing.ngc'}:0: cannot be read (")
    bad = tmp_path / "bad.nc"
    bad.write_text("G0 X1\nG1 X2\nM2\n")
    with pytest.raises(ProgramError, match=r"bad\.nc:2: G1: G1 needs a feed rate"):
        load_program(bad)
    assert all(is_program_path(f"p{s.upper()}") for s in PROGRAM_SUFFIXES)
    assert is_program_path(path) and is_program_path("a/b.tap")
    assert not is_program_path("one") and not is_program_path("traj.csv")


def test_error_type_and_message():
    err = ProgramError("p.ngc", 3, "G64", "not supported")
    assert isinstance(err, TrajectoryError) and isinstance(err, ValueError)
    assert str(err) == "p.ngc:3: G64: not supported"
    assert str(ProgramError("p.ngc", 4, "", "no motion")) == "p.ngc:4: no motion"
    copy = pickle.loads(pickle.dumps(err))
    assert (copy.source, copy.line, copy.word, copy.reason, str(copy)) == (
        "p.ngc",
        3,
        "G64",
        "not supported",
        str(err),
    )


def test_arc_radius_tolerance_absolute_and_relative():
    moves("G2 X1.0015 Y0 I0.5 F100\nM2")  # 0.0015 mm off a 0.5 mm radius: within 0.002 mm
    with pytest.raises(ProgramError, match="radius 0.5000 mm at the start, 0.5025 mm"):
        moves("G2 X1.0025 Y0 I0.5 F100\nM2")
    moves("G0 X0\nG2 X200.09 Y0 I100 F100\nM2")  # 0.09 mm off a 100 mm radius: within 1e-3
    with pytest.raises(ProgramError, match="radius 100.0000 mm at the start, 100.1100"):
        moves("G0 X0\nG2 X200.11 Y0 I100 F100\nM2")


# -- the refusal table -----------------------------------------------------------------------

REFUSALS = [
    # (program, line, word, reason substring)
    ("G0 X1\nG64\nM2", 2, "G64", "G64 is not supported (path blending"),
    ("G28 X0\nM2", 1, "G28", "not supported"),
    ("G38.2 Z-5 F10\nM2", 1, "G38.2", "probing"),
    ("G17.1\nG0 X1\nM2", 1, "G17.1", "not supported"),
    ("G1.5 X1\nM2", 1, "G1.5", "not supported"),
    ("G0 X1\nM3\nM2", 2, "M3", "spindle/coolant/tool change are not part of this machine"),
    ("G0 X1\nM0\nM2", 2, "M0", "program stop is not supported"),
    ("G0 X1\nM47\nM2", 2, "M47", "not supported"),
    ("G0 X1 Q2\nM2", 1, "Q2", "Q is not supported"),
    ("G0 X1 C5\nM2", 1, "C5", "the machine's gamma is not programmable"),
    ("S1000\nG0 X1\nM2", 1, "S1000", "spindle/coolant/tool change"),
    ("T1 M6\nG0 X1\nM2", 1, "T1", "tool"),
    ("G0 U1\nM2", 1, "U1", "U, V, W"),
    ("G0 X1 E5\nM2", 1, "E5", "E is not supported"),
    ("G0 X1\nG1 X10\nM2", 2, "G1", "G1 needs a feed rate: no F set yet"),
    ("G2 X10 I5\nM2", 1, "G2", "G2 needs a feed rate: no F set yet"),
    ("G1 X1 F0\nM2", 1, "F0", "feed rate must be positive"),
    ("G1 X1 F-5\nM2", 1, "F-5", "feed rate must be positive"),
    ("G21\nX10\nM2", 2, "X10", "axis words with no motion mode active"),
    ("G1 X1 F100\nG80\nX2\nM2", 3, "X2", "axis words with no motion mode active"),
    ("G0 X0\nG2 X10 Y0 I5 R5 F100\nM2", 2, "R5", "R or I/J/K, not both"),
    ("G2 X10 Y0 F100\nM2", 1, "G2", "G2 needs a centre"),
    ("G2 X10 K5 F100\nM2", 1, "K5", "K is not a centre offset in the G17 (X-Y) plane"),
    ("G18 G2 X10 J5 F100\nM2", 1, "J5", "J is not a centre offset in the G18"),
    ("G0 X0\nG2 X10 Y0 I4 F100\nM2", 2, "G2", "radius 4.0000 mm at the start, 6.0000 mm"),
    ("G2 X30 R10 F100\nM2", 1, "R10", "chord 30 mm is longer than 2R = 20 mm"),
    ("G0 X5\nG2 X5 Y0 R5 F100\nM2", 2, "R5", "a full circle needs I/J/K"),
    ("G2 X10 I0 J0 F100\nM2", 1, "G2", "zero radius"),
    ("G0 X1\nG2 Z5 I1 F100\nM2", 2, "G2", "X and Y words missing"),
    ("G1 X1 I1 F100\nM2", 1, "I1", "I only with G2/G3"),
    ("G0 X1\nG4\nM2", 2, "G4", "G4 needs P"),
    ("G0 X1\nG4 P-1\nM2", 2, "P-1", "dwell time must not be negative"),
    ("G0 X1\nG4 P1 X5\nM2", 2, "G4", "G4 takes no axis words"),
    ("G4 G1 X1 P1 F100\nM2", 1, "G4", "G4 and G1 in one block"),
    ("G1 X1 F100 P2\nM2", 1, "P2", "P (dwell seconds) only with G4"),
    ("G0 X1 X2\nM2", 1, "X2", "X appears twice in one block"),
    ("G1 X1 F100 F200\nM2", 1, "F200", "F appears twice"),
    ("G0 G1 X1\nM2", 1, "G1", "G0 and G1 are both in the motion group"),
    ("G20 G21 G0 X1\nM2", 1, "G21", "G20 and G21 are both in the units group"),
    ("G0 X1\nM2 M30", 2, "M30", "two M words"),
    ("G0 X1.2.3\nM2", 1, "X1.2.3", "malformed number '1.2.3'"),
    ("G0 X-\nM2", 1, "X-", "malformed number '-'"),
    ("G0 X1\nG\nM2", 2, "G", "G without a number"),
    ("10 G0 X1\nM2", 1, "10", "a number without a letter"),
    ("G0 X1 (oops\nM2", 1, "(", "unclosed comment"),
    ("G0 X1 (a (b))\nM2", 1, "(", "nested comment"),
    ("G0 X1 )\nM2", 1, ")", "')' without '('"),
    ("#1=5\nG0 X1\nM2", 1, "#", "parameters (#) are not supported"),
    ("G0 X#1\nM2", 1, "#", "parameters (#)"),
    ("G0 X[1+2]\nM2", 1, "[", "expressions ([...]) are not supported"),
    ("O100 sub\nG0 X1\nM2", 1, "O100", "O-words"),
    ("/G0 X1\nM2", 1, "/", "block delete (/) is not supported"),
    ("G0 X1 %\nM2", 1, "%", "'%' only on a line of its own"),
    ("G0 X1 *\nM2", 1, "*", "unexpected character"),
    ("G0 N10 X1\nM2", 1, "N10", "N (line number) only as the first word"),
    ("G0 X10\nG2 X0 Y10 \u0131-10 F60\nM2", 2, "\u0131", "unexpected character"),  # dotless i
    ("G0 X\u0661\nM2", 1, "\u0661", "unexpected character"),  # an Arabic-Indic digit
    ("G80 G1 X1 F100\nM2", 1, "G1", "G80 and G1 are both in the motion group"),
    ("G0 X1\nG0 X2\n", 2, "", "does not end with M2 or M30"),
    ("G0 X1\n\n(comment)\n", 3, "", "does not end with M2 or M30"),
    ("%\nG0 X1\n%\nM2\n", 3, "", "does not end with M2 or M30"),
    ("", 1, "", "does not end with M2 or M30"),
    ("G4 P1\nM2", 2, "", "no motion"),
    ("G21\nG1 X0 F100\nM30", 3, "", "no motion"),
]


@pytest.mark.parametrize("text, line, word, reason", REFUSALS)
def test_refusals(text, line, word, reason):
    with pytest.raises(ProgramError) as info:
        parse_program(text, source="part.ngc")
    err = info.value
    assert (err.line, err.word) == (line, word), str(err)
    assert reason in err.reason, str(err)
    assert err.source == "part.ngc"
    assert str(err).startswith(f"part.ngc:{line}:")
    assert str(err).endswith(err.reason)


def test_refusal_table_is_broad():
    assert len(REFUSALS) >= 15


# -- properties ------------------------------------------------------------------------------

PLANES = {17: (2, (0, 1), "IJ"), 18: (1, (2, 0), "KI"), 19: (0, (1, 2), "JK")}
coord = st.floats(-200, 200, allow_nan=False)


@PROPERTY
@given(
    plane=st.sampled_from(sorted(PLANES)),
    ccw=st.booleans(),
    start=st.tuples(coord, coord, coord),
    radius=st.floats(0.5, 150),
    theta0=st.floats(-math.pi, math.pi),
    sweep=st.floats(0.02, 2 * math.pi - 0.02),
    full=st.booleans(),
    dh=st.floats(-50, 50),
    ab=st.tuples(st.floats(-30, 30), st.floats(-30, 30)),
    datum=st.tuples(coord, coord, coord),
)
def test_arc_geometry_property(plane, ccw, start, radius, theta0, sweep, full, dh, ab, datum):
    normal, (a, b), letters = PLANES[plane]
    ab = tuple(float(num(v)) for v in ab)
    start = np.array([float(num(v)) for v in start])
    centre = start.copy()
    centre[a] -= radius * math.cos(theta0)
    centre[b] -= radius * math.sin(theta0)
    offsets = [float(num(centre[i] - start[i])) for i in (a, b)]
    centre[a], centre[b] = start[a] + offsets[0], start[b] + offsets[1]
    signed = (2 * math.pi if full else sweep) * (1 if ccw else -1)
    end = start.copy()
    if not full:
        end[a] = centre[a] + radius * math.cos(theta0 + signed)
        end[b] = centre[b] + radius * math.sin(theta0 + signed)
    end[normal] += dh
    end = np.array([float(num(v)) for v in end])
    ij = " ".join(f"{ch}{num(v)}" for ch, v in zip(letters, offsets))
    text = (
        f"G0 X{num(start[0])} Y{num(start[1])} Z{num(start[2])}\n"
        f"G{plane} G{3 if ccw else 2} X{num(end[0])} Y{num(end[1])} Z{num(end[2])} "
        f"A{num(ab[0])} B{num(ab[1])} {ij} F100\nM2"
    )
    arc = moves(text, datum_mm=datum)[-1]
    shift = np.array([*datum, 0.0, 0.0])
    machine_start = np.array([*start, 0.0, 0.0]) + shift
    machine_end = np.array([*end, *np.radians(ab)]) + shift
    assert arc.kind == "arc" and arc.plane == normal
    close(arc.point(0.0), machine_start)
    close(arc.point(1.0), machine_end)
    close(arc.center, centre + np.array(datum), tol=1e-9)
    assert arc.sweep_rad == pytest.approx(signed, abs=1e-6)
    assert 0 < abs(arc.sweep_rad) <= 2 * math.pi
    u = np.linspace(0, 1, 9)
    pts = arc.point(u)
    in_plane = np.hypot(pts[:, a] - arc.center[a], pts[:, b] - arc.center[b])
    close(in_plane, np.full(9, radius), tol=1e-6)  # the program's 9 digits
    close(pts[:, normal], machine_start[normal] + u * dh, tol=1e-9)
    close(pts[:, 3:], np.outer(u, np.radians(ab)), tol=1e-12)


@PROPERTY
@given(
    plane=st.sampled_from(sorted(PLANES)),
    ccw=st.booleans(),
    p0=st.tuples(coord, coord),
    p1=st.tuples(coord, coord),
    slack=st.floats(1.0, 3.0),
    major=st.booleans(),
)
def test_r_arc_property(plane, ccw, p0, p1, slack, major):
    normal, (a, b), _ = PLANES[plane]
    chord = math.dist(p0, p1)
    assume(chord > 1e-3)
    r = float(num(0.5 * chord * slack))
    assume(abs(r - 0.5 * chord) > 1e-6)  # not a half circle: minor and major differ
    start, end = np.zeros(3), np.zeros(3)
    start[a], start[b] = (float(num(v)) for v in p0)
    end[a], end[b] = (float(num(v)) for v in p1)
    axes = " ".join(f"{ch}{num(v)}" for ch, v in zip("XYZ", end))
    text = (
        f"G0 X{num(start[0])} Y{num(start[1])} Z{num(start[2])}\n"
        f"G{plane} G{3 if ccw else 2} {axes} R{num(-r if major else r)} F100\nM2"
    )
    arc = moves(text)[-1]
    assert (abs(arc.sweep_rad) > math.pi) == major
    assert (arc.sweep_rad > 0) == ccw
    assert np.linalg.norm(arc.center - start) == pytest.approx(r, abs=1e-9)
    assert np.linalg.norm(arc.center - end) == pytest.approx(r, abs=1e-9)
    close(arc.point(0.0)[:3], start)
    close(arc.point(1.0)[:3], end)


block = st.tuples(
    st.sampled_from(["G0", "G1", "G2", "G3"]),
    st.sampled_from(sorted(PLANES)),
    st.tuples(coord, coord, coord),  # line: the end point; arc: (radius, sweep, dh) sources
    st.tuples(st.floats(-20, 20), st.floats(-20, 20)),
)


@PROPERTY
@given(blocks=st.lists(block, min_size=1, max_size=12), datum=st.tuples(coord, coord, coord))
def test_program_continuity_property(blocks, datum):
    here = np.zeros(3)
    lines = ["F300"]
    for code, plane, values, ab in blocks:
        normal, (a, b), letters = PLANES[plane]
        end = np.array(values)
        ij = ""
        if code in ("G2", "G3"):
            radius = 1.0 + abs(values[0]) / 4
            theta0 = values[1] / 40
            sweep = (0.1 + abs(values[2]) / 40) * (1 if code == "G3" else -1)
            offsets = [float(num(-radius * f(theta0))) for f in (math.cos, math.sin)]
            centre = (here[a] + offsets[0], here[b] + offsets[1])
            end = here.copy()
            end[a] = centre[0] + radius * math.cos(theta0 + sweep)
            end[b] = centre[1] + radius * math.sin(theta0 + sweep)
            end[normal] += values[2] / 10
            ij = " " + " ".join(f"{ch}{num(v)}" for ch, v in zip(letters, offsets))
        end = np.array([float(num(v)) for v in end])
        axes = " ".join(f"{ch}{num(v)}" for ch, v in zip("XYZ", end))
        lines.append(f"G{plane} {code} {axes} A{num(ab[0])} B{num(ab[1])}{ij}")
        here = end
    lines.append("M2")
    try:
        prog = parse_program("\n".join(lines), datum_mm=datum)
    except ProgramError as err:
        assert "no motion" in err.reason  # every block went nowhere
        return
    ms = prog.moves
    close(ms[0].start, [*datum, 0, 0])
    for prev, nxt in zip(ms, ms[1:]):
        np.testing.assert_array_equal(nxt.start, prev.end)
    for m in ms:
        close(m.point(0.0), m.start)
        close(m.point(1.0), m.end)
    close(ms[-1].end[:3], here + np.array(datum))
