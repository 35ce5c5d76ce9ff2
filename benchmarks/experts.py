"""Scripted-expert success over seeded starts, per task (target: >= 90 %).

    .venv/bin/python benchmarks/experts.py            # 50 starts per task (minutes)
    .venv/bin/python benchmarks/experts.py --quick    # 2 starts per task (smoke)

Seeds seed .. seed + episodes - 1 (the experts were tuned on seeds 200-215). "corrected"
counts the episodes in which the expert felt a contact and acted on it (its
`correction_phases`: lift-and-correct for insertion and threads, the back-off for object
search, the pivot for peg reorientation, the carry to the felt class's bin for ball
sorting). Writes benchmarks/results/experts[_quick]_<S>px.json.
"""

from __future__ import annotations

import numpy as np
from _sim_common import expert_episode, make_task_env, n_episodes, parser, write


def main() -> None:
    args = parser(__doc__, episodes=50, quick_episodes=2).parse_args()
    results = {}
    for name in args.tasks:
        env = make_task_env(name, args.image_size)
        episodes = [expert_episode(env, args.seed + i) for i in range(n_episodes(args))]
        env.close()
        corrected = sum(e["corrected"] for e in episodes)
        results[name] = {
            "episodes": len(episodes),
            "success_rate": float(np.mean([e["success"] for e in episodes])),
            "mean_length": float(np.mean([e["length"] for e in episodes])),
            "corrected": corrected,
            "max_penetration_mm": max(e["max_penetration_mm"] for e in episodes),
            "failed_seeds": [e["seed"] for e in episodes if not e["success"]],
        }
        r = results[name]
        print(
            f"{name:22s} success {r['success_rate']:.2f} ({len(episodes)} starts)  mean length {r['mean_length']:.1f}"
            f"  corrected {corrected}  max penetration {r['max_penetration_mm']:.2f} mm  failed {r['failed_seeds']}"
        )
    write("experts", args, results)


if __name__ == "__main__":
    main()
