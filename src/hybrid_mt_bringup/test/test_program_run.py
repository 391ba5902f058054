"""demo --program's judgement of a part program's run (program_run) and its refusals (#18)."""

from __future__ import annotations

import numpy as np

from hybrid_mt_bringup import demo
from hybrid_mt_bringup.program_run import CORNER_RADIUS_MM, contour_summary
from hybrid_mt_control.part_program import parse_program

SQUARE = "G21 G90\nG1 X10 F300\nG1 Y10\nG1 X0\nM30\n"


def test_contour_summary_reports_the_true_distance_overall_and_at_corners():
    program = parse_program(SQUARE, "square.ngc", (0.0, 0.0, 0.0))
    # On the path, 0.2 mm off the first edge, and 0.5 mm outside the corner at (10, 0).
    tool = np.array([[2.0, 0.0, 0.0], [5.0, 0.2, 0.0], [10.3, -0.4, 0.0], [10.0, 5.0, 0.0]])
    estimate = np.array([0.0, 0.25, 0.45, 0.0])
    summary, true_mm, corners = contour_summary(program, tool, estimate)
    assert true_mm.shape == (4,) and corners.shape == (2, 3)
    assert summary["corners"] == 2  # (10, 0) and (10, 10)
    assert summary["samples_at_corners"] == 1  # only (10.3, -0.4) is within 1 mm of one
    assert CORNER_RADIUS_MM == 1.0
    true = summary["true_distance"]
    assert abs(true["all"]["max_mm"] - 0.5) <= 0.0025
    assert abs(true["at_corners"]["max_mm"] - 0.5) <= 0.0025
    assert summary["estimate"]["at_corners"]["max_mm"] == 0.45
    assert summary["estimate"]["all"]["max_mm"] == 0.45


def test_a_bad_program_is_refused_in_one_line_before_any_node_starts(tmp_path, capsys):
    bad = tmp_path / "bad.ngc"
    bad.write_text("G21 G90\nG1 X5\nM30\n")  # no feed
    assert demo.main(["--program", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"demo: error: --program {bad}: {bad}:2:")
    assert "feed" in err[0]
    assert not (tmp_path / "out").exists()
