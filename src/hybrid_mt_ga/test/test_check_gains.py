"""check_gains: the certificate as a table, exit 0 (certified), 1 (not), 2 (bad input)."""

from pathlib import Path

import numpy as np

from hybrid_mt_control.gains import Gains
from hybrid_mt_ga.check_gains_cli import main
from hybrid_mt_ga.gains_file import write_gains_file

ROOT = Path(__file__).resolve().parents[3]
UNCERTIFIED = ROOT / "test/fixtures/gains_three_2884bd6.yaml"


def stable_file(tmp_path: Path) -> Path:
    gains = Gains(np.full(6, 0.1), np.full(6, 1.0), np.full(6, 150.0), np.full(6, 10.0))
    return write_gains_file(tmp_path / "stable.yaml", gains, "CCPM")


def test_certified_gains_exit_0_with_the_table(tmp_path, capsys):
    assert main([str(stable_file(tmp_path)), "--trajectory", "three"]) == 0
    out = capsys.readouterr().out
    assert out.strip().splitlines()[-1].startswith("certified: spectral radius at most 0.99")
    assert "path t=" in out and "still" in out and "diagonal 123" in out
    for axis in ("x", "y", "z", "alpha", "beta", "gamma"):
        assert sum(line.startswith(f"{axis} ") for line in out.splitlines()) == 6  # mu x delay


def test_the_gains_of_2884bd6_exit_1_naming_the_axis_and_the_margin(capsys):
    assert main([str(UNCERTIFIED)]) == 1
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last == "not certified: axis alpha: unstable: spectral radius 1.05295 per period " + (
        "(still, mu 1)"
    )


def test_a_level_is_certified_as_the_controller_runs_it(capsys):
    assert main([str(UNCERTIFIED), "--level", "US"]) == 1
    assert "at US" in capsys.readouterr().out


def test_bad_input_exits_2_in_one_line(tmp_path, capsys):
    assert main([str(tmp_path / "missing.yaml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("check_gains: error: gains file")
    assert main([str(stable_file(tmp_path)), "--trajectory", "four"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("check_gains: error: --trajectory four")
