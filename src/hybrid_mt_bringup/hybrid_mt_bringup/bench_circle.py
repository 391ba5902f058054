"""The bench's closed circle path as a trajectory CSV, and gains tuned for it (the realtime bench
and the soak run on them)."""

from __future__ import annotations

from pathlib import Path

# numpy, rclpy and the stack's modules (numba kernels) are imported where they are used, so
# bench --help answers at once.


def _circle_csv(path: Path, duration_s: float, period_s: float = 0.02) -> Path:
    """A closed 10 s circle (x-y 8 mm radius, small z and tilt waves) repeated for duration_s:
    the samples of ``long_paths.bench_circle``, written as a trajectory CSV."""
    from hybrid_mt_control.long_paths import bench_circle
    from hybrid_mt_control.trajectories import write_trajectory_csv

    return write_trajectory_csv(bench_circle(duration_s, period_s), path)


def circle_gains(directory: Path, seed: int = 1) -> Path:
    """Gains tuned (loop-wise, up to CCPM, at mu = 1) on two laps of the circle path, written to
    ``directory``/gains_circle.yaml. The realtime runs use them: gains tuned for trajectory three
    track the circle badly even without any latency (contour error up to 25 mm in the in-process
    simulator, which trips the 10 mm following-error HOLD), so they would measure the gains,
    not the timing."""
    from hybrid_mt_control.gains import LEVEL_CCPM
    from hybrid_mt_control.trajectories import trajectory_from_csv
    from hybrid_mt_ga.gains_file import write_gains_file
    from hybrid_mt_ga.genome import GASettings
    from hybrid_mt_ga.tuning import tune_loopwise

    laps = trajectory_from_csv(_circle_csv(directory / "circle_two_laps.csv", 20.0))
    outcome = tune_loopwise(laps, settings=GASettings(seed=seed))
    path = directory / "gains_circle.yaml"
    level = outcome.levels[-1]
    write_gains_file(
        path,
        level.gains,
        LEVEL_CCPM,
        f"tuned on two laps of the bench circle, seed {seed}: IAE "
        f"{level.iae_position_mm:.4f} mm, Er,max {level.er_max_position_mm:.4f} mm",
    )
    return path
