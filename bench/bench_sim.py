"""Simulated time over wall time for the grasp scene, in one run and on one core:

1. physics alone (the robot holding its start posture over the can, 1 kHz),
2. physics + control (Algorithm 1 at 100 Hz on the fitted primitive),
3. physics + control + GPIS: the full grasp loop with a GPIS potential (250 stereo points), the
   touches fused as they happen and the object tracked by the camera every 0.2 s while reaching
   (gpis_grasp.grasp.run_grasp, reach phase and lift); and the same grasp without the tracking,
   to show what it costs.

Goal: >= 10x real time. Run: ``python bench/bench_sim.py``.
"""

from __future__ import annotations

import math
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from gpis_grasp.grasp import GraspConfig, RecordConfig, run_grasp  # noqa: E402
from gpis_grasp.robot import load_default_robot  # noqa: E402
from gpis_grasp.sim import PhysicsConfig, build_scene  # noqa: E402
from gpis_grasp.tracking import TrackerConfig  # noqa: E402


def physics_alone(seconds: float = 5.0) -> float:
    sc = build_scene("can", **PhysicsConfig().world_options())
    t0 = time.perf_counter()
    sc.sim.step(int(seconds / sc.sim.time_step))
    return seconds / (time.perf_counter() - t0)


def physics_and_control(seconds: float = 5.0) -> float:
    from gpis_grasp.controller import ReachGraspController
    from gpis_grasp.objects import OBJECTS
    from gpis_grasp.scene import DEFAULT_PLACEMENT

    robot = load_default_robot()
    sc = build_scene("can", **PhysicsConfig().world_options())
    ctrl = ReachGraspController(robot, OBJECTS["can"].potential(DEFAULT_PLACEMENT))
    t0 = time.perf_counter()
    for _ in range(int(seconds / 0.01)):
        st = sc.sim.tactile()
        sc.sim.set_targets(ctrl.step(sc.sim.q(), sc.sim.dq(), st.totals))
        sc.sim.step(10)
    return seconds / (time.perf_counter() - t0)


def full_loop(track_every: float = 0.2) -> tuple[float, float, dict]:
    """The full grasp with the shape metric only where the experiment asks for it (perceived and
    at the grasp): real-time factor of the closed loop alone (physics + control + touch fusion +
    tracking + logging, every step of reach, squeeze, lift and hold) and of the whole run with
    setup."""
    cfg = GraspConfig(
        obj="can",
        mode="gpis",
        seed=0,
        record=RecordConfig(metric_every=math.inf),
        tracking=TrackerConfig(every=track_every),
    )
    r = run_grasp(cfg)
    s = r.summary
    return s["simulated_time"] / s["loop_wall_time"], s["simulated_time"] / s["wall_time"], s


def main() -> None:
    a = physics_alone()
    b = physics_and_control()
    c, c_all, s = full_loop()
    d, _, s_off = full_loop(math.inf)
    print("grasp scene (can), 1 kHz physics, 100 Hz control, one core; simulated / wall time:")
    print(f"  physics alone                     {a:6.1f} x real time")
    print(f"  physics + control                 {b:6.1f} x real time")
    print(
        f"  physics + control + GPIS updates  {c:6.1f} x real time "
        f"(full grasp: {s['simulated_time']:.1f} s simulated, GPIS {s['gpis_size']} observations, "
        f"{s['touches_used']} touches fused, {s['track_moves']} tracking moves, "
        f"success {s['success']})"
    )
    print(
        f"  ... the same grasp without tracking {d:6.1f} x real time "
        f"(tracking costs {100 * (d / c - 1):.0f}% more wall time; success {s_off['success']})"
    )
    print(
        "  the same run with setup (scene, stereo, GPIS fit, two shape metrics) "
        f"{c_all:6.1f} x real time"
    )
    print(
        f"  goal >= 10x: {'met' if min(a, b, c) >= 10 else 'NOT met'} (slowest {min(a, b, c):.1f}x)"
    )


if __name__ == "__main__":
    main()
