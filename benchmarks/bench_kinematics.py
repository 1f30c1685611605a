"""Kinematics speed: felt G over 1e6 samples (vectorised) and per call on the scalar path.

Run: python benchmarks/bench_kinematics.py   (prints microseconds; nothing is asserted)
"""

from __future__ import annotations

import platform

import numpy as np
from timing import best_of

from core import kinematics as kin
from core.machine import load_machine


def main() -> None:
    print(
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"numpy {np.__version__}"
    )
    rng = np.random.default_rng(0)
    n = 1_000_000
    for kind in ("cfs", "sdt"):
        machine = load_machine(kind)
        q, dq, ddq = (rng.uniform(-3, 3, (n, machine.n_axes)) for _ in range(3))
        t, _ = best_of(lambda: kin.felt_g(machine, q, dq, ddq), 3)  # noqa: B023
        print(f"{kind} felt_g, 1e6 samples vectorised: {t * 1e6 / n:.3f} us/sample ({t:.3f} s)")
        t, _ = best_of(lambda: kin.felt_angular_velocity(machine, q, dq), 3)  # noqa: B023
        print(f"{kind} felt_angular_velocity vectorised: {t * 1e6 / n:.3f} us/sample")
        gx0, gy0 = kin.arm_frame_g(machine.a1, dq[:, 0], ddq[:, 0])
        t, _ = best_of(lambda: kin.gimbal_angles(gx0, gy0, 0.0, 0.0), 3)  # noqa: B023
        print(f"{kind} gimbal_angles vectorised: {t * 1e6 / n:.3f} us/sample")
        calls = 100_000
        samples = [tuple(map(float, row)) for row in q[:calls]]
        rates = [tuple(map(float, row)) for row in dq[:calls]]
        accs = [tuple(map(float, row)) for row in ddq[:calls]]

        def scalar() -> None:
            for a, b, c in zip(samples, rates, accs, strict=True):  # noqa: B023
                kin.felt_state(machine, a, b, c)  # noqa: B023

        t, _ = best_of(scalar, 3)
        print(f"{kind} felt_state scalar path: {t * 1e6 / calls:.2f} us/call")


if __name__ == "__main__":
    main()
