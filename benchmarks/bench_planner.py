"""Planning speed: a 10-minute combat profile (the Burton-style SACM flown five times).

Run: python benchmarks/bench_planner.py   (prints seconds; nothing is asserted)
"""

from __future__ import annotations

import platform

from timing import best_of

from core.library import builtin
from core.machine import load_machine
from core.planner import plan
from core.profile import Hold, Profile
from core.replan import brake, descent, held_at_end
from core.report import preflight


def main() -> None:
    print(f"{platform.machine()}, Python {platform.python_version()}")
    cfs = load_machine("cfs")
    sacm = builtin("sacm-burton")
    # Five engagements with 8 s at baseline between them: straight back-to-back, the offset to
    # baseline at 2 G/s would meet the next 6 G/s onset in a V that the pitch gimbal cannot turn.
    rest = Hold(type="hold", duration_s=8.0)
    combat = Profile(
        name="SACM x5", baseline_g=sacm.baseline_g, segments=[*sacm.segments, rest] * 5
    )
    seconds, planned = best_of(lambda: plan(combat, cfs), 3)
    traj = planned.trajectory
    print(
        f"plan a {traj.duration / 60:.1f}-minute run ({len(traj)} samples, profile "
        f"{(planned.profile_end - planned.profile_start) / 60:.1f} min): {seconds:.3f} s, "
        f"feasible={planned.feasible}"
    )
    seconds, _ = best_of(lambda: preflight(planned), 3)
    print(f"pre-flight report: {seconds:.3f} s")
    for profile_id in ("ror-9g", "gor-0.1", "usaf-7.5g-sequence"):
        profile = builtin(profile_id)
        seconds, planned = best_of(lambda p=profile: plan(p, cfs), 3)
        print(f"plan {profile_id} ({planned.trajectory.duration:.0f} s): {seconds:.3f} s")
    planned = plan(builtin("ror-9g"), cfs)
    k = int(len(planned.trajectory) * 0.3)
    seconds, braked = best_of(lambda: brake(planned, k, phase="abort"), 5)
    samples = len(braked.trajectory)
    print(
        f"abort brake, {samples} samples: {seconds * 1e3:.1f} ms "
        f"({seconds / samples * 1e6:.0f} us per 5 ms sample)"
    )
    seconds, _ = best_of(lambda: descent(cfs, held_at_end(braked), baseline_g=1.4), 5)
    print(f"abort descent from {braked.trajectory.g[-1]:.1f} G: {seconds * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
