"""Writes the example trajectories of this folder (not in the paper; the results in docs/results
are also reported on them): python examples/trajectories/make.py

lemniscate.csv     figure-eight in x-y (16 x 8 mm), z rising 0.5 mm/s, alpha 3 deg swing
rounded_square.csv rounded square in x-y (12 mm, p = 4 norm), z fixed, beta 4 deg swing
Both 10 s at the 20 ms control period, z at the paper's trajectory-three datum (257.5 mm).
"""

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PERIOD_S, DURATION_S = 0.02, 10.0
Z_MM = 257.5
DEG = np.pi / 180.0


def write(name: str, pose: np.ndarray, t: np.ndarray) -> None:
    rows = ["t_s,x_mm,y_mm,z_mm,alpha_rad,beta_rad,gamma_rad"]
    rows += [f"{ti:.2f}," + ",".join(f"{v:.9g}" for v in p) for ti, p in zip(t, pose)]
    (HERE / f"{name}.csv").write_text("\n".join(rows) + "\n")


def main() -> None:
    t = np.round(np.arange(0.0, DURATION_S + PERIOD_S / 2, PERIOD_S), 10)
    zero = np.zeros_like(t)
    w = 0.6
    write(
        "lemniscate",
        np.stack(
            [8 * np.sin(w * t), 4 * np.sin(2 * w * t), Z_MM + 0.5 * t, 3 * DEG * np.sin(w * t)]
            + [zero, zero],
            axis=-1,
        ),
        t,
    )
    theta = 0.7 * t
    r = 6.0 / (np.cos(theta) ** 4 + np.sin(theta) ** 4) ** 0.25
    write(
        "rounded_square",
        np.stack(
            [r * np.cos(theta), r * np.sin(theta), zero + Z_MM, zero, 4 * DEG * np.sin(0.4 * t)]
            + [zero],
            axis=-1,
        ),
        t,
    )


if __name__ == "__main__":
    main()
