"""Simulator speed: control steps per second on one core, camera and both tactile pads on.

    .venv/bin/python benchmarks/sim_speed.py            # 5 expert episodes per task
    .venv/bin/python benchmarks/sim_speed.py --quick    # 1 episode per task (smoke)

One process = one core (the notes measured that one simulator per core scales). Steps are
the expert's own episodes (free motion, contact and insertion mixed); the rate counts the
episode loop (env.step and the expert's action), per wall second and per CPU second of this
process — on a machine whose cores are shared the second is the per-core rate. The components are
timed separately on the start state: one
wrist render, one read of both pads, and one reset. Writes benchmarks/results/sim_speed[_quick]_<S>px.json.
"""

from __future__ import annotations

import time

import numpy as np
from _sim_common import expert_episode, make_task_env, n_episodes, parser, write


def per_call_ms(fn, repeats: int = 20) -> float:
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return 1000 * (time.perf_counter() - start) / repeats


def main() -> None:
    args = parser(__doc__, episodes=5, quick_episodes=1).parse_args()
    results = {}
    for name in args.tasks:
        env = make_task_env(name, args.image_size)
        reset_ms = per_call_ms(lambda: env.reset(args.seed), repeats=3)
        render_ms = per_call_ms(env.camera.render)
        tactile_ms = per_call_ms(lambda: [s.read() for s in env.sensors])
        episodes = [expert_episode(env, args.seed + i) for i in range(n_episodes(args))]
        env.close()
        steps = sum(e["length"] for e in episodes)
        seconds = sum(e["step_seconds"] * e["length"] for e in episodes)
        cpu_seconds = sum(e["step_cpu_seconds"] * e["length"] for e in episodes)
        results[name] = {
            "steps": steps,
            "steps_per_s": steps / seconds,
            "steps_per_cpu_s": steps / cpu_seconds,
            "reset_ms": reset_ms,
            "render_ms": render_ms,
            "tactile_both_pads_ms": tactile_ms,
            "substeps": env.substeps,
            "solver_iterations": env.config.solver_iterations,
        }
        r = results[name]
        print(
            f"{name:22s} {r['steps_per_s']:6.1f} steps/s wall  {r['steps_per_cpu_s']:6.1f} per CPU s  ({steps} steps)"
            f"  reset {reset_ms:.0f} ms"
            f"  render {render_ms:.1f} ms  tactile {tactile_ms:.2f} ms  @ {args.image_size}px"
        )
    print(
        f"mean over tasks: {np.mean([r['steps_per_s'] for r in results.values()]):.1f} steps/s wall, "
        f"{np.mean([r['steps_per_cpu_s'] for r in results.values()]):.1f} per CPU s"
    )
    write("sim_speed", args, results)


if __name__ == "__main__":
    main()
