"""Does touch decide on the `contact` task setting? Its properties per task, on unseen seeds.

    .venv/bin/python benchmarks/contact_setting.py            # 100 demonstrations per task (~25 min, 2 cores)
    .venv/bin/python benchmarks/contact_setting.py --quick    # 6 per task (smoke)

Per task, from seed 10000 on (the experts were tuned on seeds below 100):
- demonstrations: `--episodes` successful expert episodes at 64 px, collected into
  benchmarks/results/contact/<the cache's store name>.zarr (resumed when there); the expert's success at
  64 px is the share of attempts that succeeded, and `--episodes-256` more episodes at 256 px
  give it at 256 px;
- contact: the share of demonstration steps, and of episodes, reaching the 3 N threshold
  (both pads' tared |field| summed); episodes with a correction (a touching step with a
  lateral move, wam.evaluate.probe.correction_steps);
- the probes (wam.evaluate.probe): held-out 8-way accuracy of the correction direction from
  both force fields + proprioception, from one pad (tactile_left, obs.tactile_pad's default)
  + proprioception, from the 16 x 16 image + proprioception, and from proprioception alone;
  chance;
- at the first felt contact of `--view-episodes` episodes: the share of the hole mouth's
  feature points the wrist camera sees (wam/sim/occlusion.py) and the size (mm) of one
  64 px pixel at the hole, against the coarse estimate's error and the clearance;
- simulator control steps per second of this process at 64 px (wall time; a shared
  machine lowers it).
Writes benchmarks/results/contact_setting[_quick].json and prints a markdown table.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

import wam
from wam.config import Config
from wam.data.store import EpisodeStore
from wam.evaluate.offline import contact_fraction
from wam.evaluate.probe import chance, correction_steps, probe_accuracy, samples_from_store
from wam.sim import make_env, make_expert
from wam.sim.camera import FOV_DEG
from wam.sim.demos import collect_demos, demo_cache_key
from wam.sim.evaluate import ExpertPolicy, evaluate_callable
from wam.sim.experts.insertion import BEFORE_CONTACT
from wam.sim.occlusion import visible_fraction
from wam.sim.settings import SETTING_TASKS
from wam.sim.signals import CONTACT_N, PADS, contact_signal

RESULTS = Path(__file__).parent / "results"
FIRST_SEED = 10_000


def config_for(task: str, image_size: int, extra: list[str]) -> Config:
    return wam.load_config(None, [f"task.name={task}", "task.setting=contact", f"obs.image_size={image_size}", *extra])


def demonstrations(task: str, episodes: int, workers: int, extra: list[str]) -> tuple[Path, dict]:
    """The 64 px demonstration store and the expert's success over the attempts it took.

    The store is named like the demonstration cache's (wam.sim.demos.demo_cache_key), so a
    changed expert, format or override collects a new store instead of meeting an old one."""
    config = config_for(task, 64, [*extra, f"data.demos={episodes}"])
    path = RESULTS / "contact" / f"{demo_cache_key(config)}.zarr"
    path.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    collect_demos(config, path, episodes, workers, first_seed=FIRST_SEED, progress=False)
    store = EpisodeStore.open(path, "r")
    attempts = int(store.seeds.max() - FIRST_SEED + 1)  # every seed up to the last stored one was tried
    return path, {
        "expert_success_64px": store.n_episodes / attempts,
        "attempts_64px": attempts,
        "collect_wall_s": round(time.perf_counter() - start, 1),
    }


def contact_properties(store: EpisodeStore) -> dict:
    episodes = [store.episode(i) for i in range(store.n_episodes)]
    touched = [np.any(contact_signal({k: e[k] for k in PADS}) > CONTACT_N) for e in episodes]
    return {
        "contact_share_steps": contact_fraction(store),
        "contact_share_episodes": float(np.mean(touched)),
        "episodes_with_correction": sum(len(correction_steps(e)) > 0 for e in episodes),
        "episodes": store.n_episodes,
    }


def probes(store: EpisodeStore) -> dict:
    samples = samples_from_store(store)
    labels = samples.labels
    return {
        "samples": len(labels),
        "chance": chance(labels),
        "touch_both_pads": probe_accuracy(samples.touch, labels),
        "touch_policy_pad": probe_accuracy(samples.pad(0), labels),
        "image": probe_accuracy(samples.image, labels),
        "proprio": probe_accuracy(samples.proprio, labels),
    }


def view_at_first_contact(task: str, episodes: int, extra: list[str]) -> dict:
    """Visible share of the hole mouth and the size of a 64 px pixel there, at the first
    contact, and this process's control steps per second over these whole episodes."""
    config = config_for(task, 64, extra)
    env = make_env(config.task, 64)
    visible, pixel_mm, offsets, clearances, steps, start = [], [], [], [], 0, time.perf_counter()
    try:
        for i in range(episodes):
            obs, expert = env.reset(FIRST_SEED + 5000 + i), make_expert(env)
            offsets.append(1000 * np.linalg.norm(env.coarse_estimate[:2] - env.socket_position()[:2]))
            clearances.append(1000 * env.clearance)
            seen = False
            for _ in range(env.time_limit):
                action = expert.act(obs)
                if expert.phase not in BEFORE_CONTACT and not seen:
                    seen = True
                    visible.append(visible_fraction(env))
                    distance = np.linalg.norm(env.camera.pose()[0] - env.view_targets()[1].mean(axis=0))
                    pixel_mm.append(1000 * 2 * distance * math.tan(math.radians(FOV_DEG / 2)) / 64)
                obs, info = env.step(action)
                steps += 1
                if info["done"]:
                    break
    finally:
        env.close()
    return {
        "steps_per_s_64px": round(steps / (time.perf_counter() - start), 1),
        "hole_drawn": config.task.socket_view == "geometry",
        "mouth_visible_at_first_contact": float(np.mean(visible)),
        "mouth_mostly_hidden_share": float(np.mean(np.asarray(visible) < 0.5)),
        "pixel_mm_at_hole_64px": float(np.mean(pixel_mm)),
        "estimate_error_mm": [float(np.min(offsets)), float(np.max(offsets))],
        "clearance_mm": [float(np.min(clearances)), float(np.max(clearances))],
    }


def success_at(task: str, image_size: int, episodes: int, workers: int, extra: list[str]) -> float:
    """The expert's success over `episodes` starts from seed FIRST_SEED + 20000 at image_size px."""
    overrides = [f"eval.episodes={episodes}", f"eval.workers={workers}", f"eval.seed={FIRST_SEED + 20_000}"]
    config = config_for(task, image_size, [*extra, *overrides])
    return evaluate_callable(ExpertPolicy(), config, execute=1, n_obs=1).success_rate


def _ranges(row: dict) -> list[float]:
    return [*row["estimate_error_mm"], *row["clearance_mm"]]


def markdown(results: dict) -> str:
    rows = [
        ("steps in contact", lambda r: f"{100 * r['contact_share_steps']:.0f} %"),
        ("episodes in contact", lambda r: f"{100 * r['contact_share_episodes']:.0f} %"),
        ("episodes with a correction", lambda r: f"{r['episodes_with_correction']} of {r['episodes']}"),
        ("probe: both force fields + proprio", lambda r: f"{100 * r['touch_both_pads']:.0f} %"),
        ("probe: one pad (tactile_left) + proprio", lambda r: f"{100 * r['touch_policy_pad']:.0f} %"),
        ("probe: image + proprio", lambda r: f"{100 * r['image']:.0f} %"),
        ("probe: proprio alone / chance", lambda r: f"{100 * r['proprio']:.0f} / {100 * r['chance']:.0f} %"),
        ("probe samples (correction steps)", lambda r: f"{r['samples']}"),
        (
            "hole drawn in the wrist image",
            lambda r: "yes" if r.get("hole_drawn", True) else "no (a mark at the estimate)",
        ),
        (
            "hole mouth in line of sight at first contact",
            lambda r: f"{100 * r['mouth_visible_at_first_contact']:.0f} %",
        ),
        ("one 64 px pixel at the hole", lambda r: f"{r['pixel_mm_at_hole_64px']:.1f} mm"),
        ("estimate error / clearance", lambda r: "{:.1f}-{:.1f} / {:.1f}-{:.1f} mm".format(*_ranges(r))),
        ("expert success 64 px", lambda r: f"{100 * r['expert_success_64px']:.0f} % of {r['attempts_64px']}"),
        ("expert success 256 px", lambda r: f"{100 * r['expert_success_256px']:.0f} % of {r['episodes_256px']}"),
        ("simulator steps/s (64 px, this run)", lambda r: f"{r['steps_per_s_64px']}"),
    ]
    tasks = list(results)
    lines = ["| | " + " | ".join(tasks) + " |", "|---" * (len(tasks) + 1) + "|"]
    lines += [f"| {name} | " + " | ".join(cell(results[t]) for t in tasks) + " |" for name, cell in rows]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smoke run: 6 demonstrations, 4 episodes at 256 px")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--episodes-256", type=int, default=50)
    ap.add_argument("--view-episodes", type=int, default=30)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tasks", nargs="*", default=list(SETTING_TASKS["contact"]))
    ap.add_argument("--set", dest="extra", action="append", default=[], help="extra config override (KEY=VALUE)")
    args = ap.parse_args()
    episodes, episodes_256, view = (6, 4, 3) if args.quick else (args.episodes, args.episodes_256, args.view_episodes)
    results = {}
    for task in args.tasks:
        path, row = demonstrations(task, episodes, args.workers, args.extra)
        store = EpisodeStore.open(path, "r")
        row.update(contact_properties(store), **probes(store), **view_at_first_contact(task, view, args.extra))
        row["expert_success_256px"] = success_at(task, 256, episodes_256, args.workers, args.extra)
        row["episodes_256px"] = episodes_256
        results[task] = row
        print(task, json.dumps(row))
    out = RESULTS / f"contact_setting{'_quick' if args.quick else ''}.json"
    out.write_text(json.dumps({"args": vars(args), "first_seed": FIRST_SEED, "tasks": results}, indent=2))
    print(markdown(results))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
