"""exit_deadline ends a process whose main thread is stuck in C code holding the GIL (as Fast DDS's
participant deletion is inside rclpy), with the status asked for and its stacks on stderr."""

import subprocess
import sys
import time

import pytest

from hybrid_mt_control.exit_deadline import arm_exit_deadline

PROGRAM = """
import ctypes, sys
from hybrid_mt_control.exit_deadline import arm_exit_deadline
arm_exit_deadline({seconds}, {status})
print("armed", flush=True)
if {stuck}:
    ctypes.PyDLL(None).sleep(30)  # a C call that keeps the GIL, as the Fast DDS spin does
print("returned", flush=True)
"""


def run(seconds: float, status: int, stuck: bool) -> tuple[subprocess.CompletedProcess, float]:
    source = PROGRAM.format(seconds=seconds, status=status, stuck=stuck)
    started = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-c", source], capture_output=True, text=True, timeout=25
    )
    return done, time.monotonic() - started


@pytest.mark.parametrize("status", [0, 3])
def test_a_process_stuck_holding_the_gil_ends_at_the_deadline_with_its_status_and_stack(status):
    done, elapsed = run(1.0, status, stuck=True)
    assert done.returncode == status
    assert "armed" in done.stdout and "returned" not in done.stdout
    assert elapsed < 10.0  # the C call alone would take 30 s
    # faulthandler's report: the reason and where the main thread was.
    assert "Timeout (0:00:00.800000)!" in done.stderr
    assert 'File "<string>", line 7' in done.stderr


def test_a_process_that_ends_in_time_is_not_touched():
    done, _ = run(5.0, 0, stuck=False)
    assert done.returncode == 0
    assert done.stdout.split() == ["armed", "returned"]
    assert "Timeout" not in done.stderr


def test_a_deadline_shorter_than_its_report_lead_is_refused():
    with pytest.raises(ValueError, match="must exceed"):
        arm_exit_deadline(0.1)
