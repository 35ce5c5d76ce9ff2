"""How often is the wrist view of the target blocked near contact? (per task, expert episodes)

    .venv/bin/python benchmarks/occlusion.py            # 20 expert episodes per task
    .venv/bin/python benchmarks/occlusion.py --quick    # 2 per task (smoke)

Definition (wam/sim/occlusion.py): the target feature is the hole mouths (insertion, the
holder of peg reorientation), the thread start (bulb screw, nut-bolt threading), the hidden
block's top face (object search) or the target bin's floor (ball sorting), sampled at 5
points per feature; a point is
visible when the ray from the camera eye reaches it unobstructed. A step is occluded when
fewer than half the points are visible, and near contact when the held object is within
10 mm of the target body. Reported: occluded fraction of near-contact steps, and of
all steps. Writes benchmarks/results/occlusion[_quick]_<S>px.json.
"""

from __future__ import annotations

from _sim_common import expert_episode, make_task_env, n_episodes, parser, write

from wam.sim.occlusion import near_contact, occluded


def main() -> None:
    args = parser(__doc__, episodes=20, quick_episodes=2).parse_args()
    results = {}
    for name in args.tasks:
        env = make_task_env(name, args.image_size)
        counts = {"near": 0, "near_occluded": 0, "steps": 0, "occluded": 0}

        def on_step(env, info):
            blocked, near = occluded(env), near_contact(env)
            counts["steps"] += 1
            counts["occluded"] += blocked
            counts["near"] += near
            counts["near_occluded"] += near and blocked

        for i in range(n_episodes(args)):
            expert_episode(env, args.seed + i, on_step)
        env.close()
        results[name] = {
            **counts,
            "near_contact_occluded_fraction": counts["near_occluded"] / max(counts["near"], 1),
            "all_steps_occluded_fraction": counts["occluded"] / max(counts["steps"], 1),
        }
        r = results[name]
        print(
            f"{name:22s} occluded near contact {r['near_contact_occluded_fraction']:.2f} ({counts['near']} steps)"
            f"  occluded overall {r['all_steps_occluded_fraction']:.2f} ({counts['steps']} steps)"
        )
    write("occlusion", args, results)


if __name__ == "__main__":
    main()
