"""What does a trained policy do where the expert corrects by touch? Its actions on the held-out
demonstrations' correction steps, beside the expert's.

    .venv/bin/python benchmarks/contact_behaviour.py sweeps/contact_touch_peg_dart.yaml

For each FINISHED trial of `--touch` (VITA-VT) and `--vision` (VITA) in the sweep: its deployable
checkpoint (the MLflow artifact checkpoints/best.pt) acts on every correction step
(wam.evaluate.probe.correction_steps: in contact, the expert moving sideways) of the held-out
episodes of the trial's own demonstration store (the last data.val_fraction of them, which
training never fitted; `--split training`: of the episodes it was trained on, to tell a policy
that does not fit them from one that does not generalise), fed the stored observation history
of that step. The first action of its chunk is compared with the expert's recorded one: the
median lateral length (mm) of each, the
share of steps whose 8-way lateral direction matches the expert's (chance: the most common
direction's share), and the mean vertical action (mm; the expert lifts off a pressed rim, +z).
The touch policy acts a second time with both force fields held at the episode's first reading.
For a policy that decodes its chunks through an action autoencoder (the flow family's
`action_ae`), the same measures of the autoencoder's reconstruction of the expert's own chunk
from that step (`ae_*`): what the policy could output at best.
Writes benchmarks/results/contact_behaviour_<sweep>.json and prints a markdown table.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import torch
from _touch_pair import finished_pair, pair_parser
from mlflow.tracking import MlflowClient

from wam.checkpoint import load_policy
from wam.data.cache import demo_cache_dir
from wam.data.obs import env_obs_to_policy
from wam.data.sampler import split_episodes
from wam.data.store import EpisodeStore
from wam.evaluate.actors import predict_chunks
from wam.evaluate.probe import chance, correction_steps, direction_class
from wam.sim.demos import demo_cache_key
from wam.sim.signals import PADS

os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
RESULTS = Path(__file__).parent / "results"
OBS_KEYS = ("image", "proprio", *PADS)


def history(episode: dict[str, np.ndarray], step: int, frames: int, held: bool) -> dict[str, np.ndarray]:
    """The stored observation history ending at `step` (the first frame repeated before the
    episode's start, as training samples it); held: the pads' fields of step 0 in every frame."""
    rows = [max(0, step - frames + 1 + k) for k in range(frames)]
    obs = {k: episode[k][rows] for k in OBS_KEYS}
    if held:
        obs.update({pad: episode[pad][[0] * frames] for pad in PADS})
    return obs if frames > 1 else {k: v[0] for k, v in obs.items()}


def behaviour(checkpoint: Path, held: bool, split: str) -> dict:
    """The policy's first actions against the expert's on the correction steps of its store's
    held-out episodes (split "held-out") or of those it was trained on ("training")."""
    policy = load_policy(checkpoint)
    config = policy.config
    path = demo_cache_dir() / f"{demo_cache_key(config)}.zarr"
    if not path.exists():
        raise SystemExit(f"{checkpoint}: its demonstration store {path} is not in the cache; run its sweep first")
    store = EpisodeStore.open(path, mode="r")
    autoencoder = getattr(policy, "action_ae", None)
    ours, theirs, decoded = [], [], []
    training, held_out = split_episodes(store.n_episodes, config.data.val_fraction)
    for i in training if split == "training" else held_out:
        episode = store.episode(i)
        for step in correction_steps(episode):
            obs = history(episode, step, config.horizon.obs, held)
            ours.append(predict_chunks(policy, env_obs_to_policy(obs, config))[0][0, :3])
            theirs.append(episode["action"][step, :3])
            if autoencoder is not None:
                decoded.append(reconstructed(policy, episode["action"], step)[:3])
    theirs_ = np.asarray(theirs, np.float64) * 1000
    labels = direction_class(theirs_[:, :2])
    out = {
        "steps": len(labels),
        "expert_lateral_mm": float(np.median(np.linalg.norm(theirs_[:, :2], axis=1))),
        "chance": chance(labels),
        "expert_z_mm": float(theirs_[:, 2].mean()),
        **measures("policy", np.asarray(ours, np.float64) * 1000, labels),
    }
    if decoded:
        out.update(measures("ae", np.asarray(decoded, np.float64) * 1000, labels))
        out.update(autoencoder_against_constant(policy, [store.episode(i)["action"] for i in held_out]))
    return out


def autoencoder_against_constant(policy: torch.nn.Module, episodes: list[np.ndarray]) -> dict:
    """ae_l1 / constant_l1 (normalised units) and latent_std / latent_abs over every chunk of
    `episodes` ((T, A) actions each; a chunk from each step, the last action repeated past the end)."""
    horizon = policy.config.horizon.action
    chunks = [chunk_at(a, s, horizon) for a in episodes for s in range(len(a))]
    with torch.inference_mode():
        x = policy.normalizer.normalize_action(torch.as_tensor(np.asarray(chunks), dtype=torch.float32))
        latents = policy.action_ae.encode(x)
        error = (policy.action_ae.decode(latents) - x).abs().mean()
    return {
        "chunks": len(chunks),
        "ae_l1": float(error),
        "constant_l1": float((x - x.median(dim=0).values).abs().mean()),
        "latent_std": float(latents.std(dim=0).mean()),
        "latent_abs": float(latents.abs().mean()),
    }


def measures(name: str, actions_mm: np.ndarray, labels: np.ndarray) -> dict:
    """Median lateral length (mm), 8-way direction match with `labels`, mean z (mm) of (N, 3) actions."""
    return {
        f"{name}_lateral_mm": float(np.median(np.linalg.norm(actions_mm[:, :2], axis=1))),
        f"{name}_direction_match": float(np.mean(direction_class(actions_mm[:, :2]) == labels)),
        f"{name}_z_mm": float(actions_mm[:, 2].mean()),
    }


def chunk_at(actions: np.ndarray, step: int, horizon: int) -> np.ndarray:
    """(horizon, A) chunk of the (T, A) `actions` from `step`, the last action repeated past the end."""
    return actions[np.minimum(np.arange(step, step + horizon), len(actions) - 1)]


def reconstructed(policy: torch.nn.Module, actions: np.ndarray, step: int) -> np.ndarray:
    """(A,) first action of the policy's action autoencoder's reconstruction of the expert's
    chunk from `step` (chunk_at), physical units."""
    chunk = torch.as_tensor(chunk_at(actions, step, policy.config.horizon.action), dtype=torch.float32)[None]
    normalizer = policy.normalizer
    with torch.inference_mode():
        return normalizer.unnormalize_action(policy.action_ae(normalizer.normalize_action(chunk)))[0, 0].numpy()


def main() -> None:
    parser = pair_parser(__doc__)
    parser.add_argument(
        "--split",
        choices=("held-out", "training"),
        default="held-out",
        help="whose correction steps: the held-out episodes' (default) or the trained-on ones' (does it fit them?)",
    )
    args = parser.parse_args()
    torch.manual_seed(0)
    torch.set_num_threads(1)
    client = MlflowClient(args.tracking_uri)
    _, done = finished_pair(client, args)
    rows = []
    for trial in done.sort_values(["variant", "task", "seed"]).to_dict("records"):
        with tempfile.TemporaryDirectory() as tmp:
            checkpoint = Path(client.download_artifacts(trial["run_id"], "checkpoints/best.pt", tmp))
            for held in (False, True) if trial["variant"] == args.touch else (False,):
                row = {"variant": trial["variant"], "task": trial["task"], "seed": int(trial["seed"]), "held": held}
                rows.append({**row, "split": args.split, **behaviour(checkpoint, held, args.split)})
                print(json.dumps(rows[-1]), flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    suffix = "" if args.split == "held-out" else f"_{args.split}"
    out = RESULTS / f"contact_behaviour_{Path(args.sweep).stem}{suffix}.json"
    out.write_text(json.dumps(rows, indent=2) + "\n")
    print(
        "| policy | task | seed | steps | lateral mm: policy / its autoencoder / expert | direction match: "
        "policy / autoencoder (chance) | z mm: policy / autoencoder / expert |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        name = r["variant"] + (", touch held" if r["held"] else "")
        ae = "ae_lateral_mm" in r
        print(
            f"| {name} | {r['task']} | {r['seed']} | {r['steps']} | {r['policy_lateral_mm']:.3f} / "
            + (f"{r['ae_lateral_mm']:.3f}" if ae else "-")
            + f" / {r['expert_lateral_mm']:.2f} | {100 * r['policy_direction_match']:.0f} % / "
            + (f"{100 * r['ae_direction_match']:.0f} %" if ae else "-")
            + f" ({100 * r['chance']:.0f} %) | {r['policy_z_mm']:+.2f} / "
            + (f"{r['ae_z_mm']:+.2f}" if ae else "-")
            + f" / {r['expert_z_mm']:+.2f} |"
        )
    print("\n| policy | seed | chunks | autoencoder L1 / best constant's L1 | latent std across chunks / latent size |")
    print("|---|---|---|---|---|")
    for r in rows:
        if "ae_l1" in r and not r["held"]:
            print(
                f"| {r['variant']} | {r['seed']} | {r['chunks']} | {r['ae_l1']:.4f} / {r['constant_l1']:.4f} | "
                f"{r['latent_std']:.4f} / {r['latent_abs']:.3f} |"
            )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
