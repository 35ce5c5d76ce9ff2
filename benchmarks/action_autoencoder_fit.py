"""Can the flow family's action autoencoder fit a demonstration store's chunks at all? It is
trained alone (the paper's L1 reconstruction; the `cpu_study` preset's sizes, batch, gradient
clip and optimiser: AdamW with training's warm-up and cosine decay, wam.train.scheduled_adamw)
on the chunks of the store's training episodes, and scored on its held-out episodes against the
best constant chunk (the per-element median). Three rows: actions min-max normalised
(action.normalization=min_max, the default) or standardised (mean_std), at train.lr, and
standardised at 10x train.lr (model.action_ae_lr_scale=10); the normaliser is the policies' own
(wam.nn.normalizer) fitted on the training episodes (wam.data.stats).

    .venv/bin/python benchmarks/action_autoencoder_fit.py STORE.zarr [--steps 2000]

A ratio (autoencoder L1 / constant L1) near 1 and latents that hardly differ across chunks
(`latent_std` against `latent_abs`) mean the autoencoder decodes every chunk to about the same
one, whatever its input. Writes benchmarks/results/action_autoencoder_fit_<store>.json and prints
a markdown table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from contact_behaviour import chunk_at

import wam
from wam.data.sampler import split_episodes
from wam.data.stats import compute_stats
from wam.data.store import EpisodeStore
from wam.nn.action_ae import ActionAutoencoder
from wam.nn.normalizer import Normalizer
from wam.train import scheduled_adamw

RESULTS = Path(__file__).parent / "results"
PRESET = "cpu_study"


def chunks(store: EpisodeStore, episodes: list[int], horizon: int) -> torch.Tensor:
    """(N, horizon, A) physical action chunks, one from each step (the last action repeated past the end)."""
    out = []
    for i in episodes:
        actions = store.episode(i)["action"]
        out += [chunk_at(actions, s, horizon) for s in range(len(actions))]
    return torch.as_tensor(np.asarray(out), dtype=torch.float32)


def fit(
    train: torch.Tensor, test: torch.Tensor, stats: dict, kind: str, lr_scale: float, steps: int, seed: int
) -> dict:
    """The autoencoder trained `steps` steps on the (N, H, A) physical `train` chunks, scored on `test`."""
    config = wam.load_config(PRESET, [f"train.steps={steps}"])
    model, opt = config.model, config.train
    torch.manual_seed(seed)
    normalizer = Normalizer(train.shape[-1], config.obs.proprio_dim, action_normalization=kind)
    normalizer.load_stats(stats)
    x_train, x_test = normalizer.normalize_action(train), normalizer.normalize_action(test)
    ae = ActionAutoencoder(
        config.horizon.action,
        train.shape[-1],
        model.action_latent_dim,
        model.action_ae_hidden,
        model.action_encoder_layers,
        model.action_encoder_kernel,
        model.action_encoder_stride,
        model.action_decoder_layers,
    )
    optimizer, schedule = scheduled_adamw([(list(ae.parameters()), lr_scale)], opt)
    for _ in range(steps):
        batch = x_train[torch.randint(0, len(x_train), (opt.batch_size,))]
        loss = (ae(batch) - batch).abs().mean()
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(ae.parameters(), opt.grad_clip)
        optimizer.step()
        schedule.step()
    with torch.inference_mode():
        latents = ae.encode(x_test)
        error = float((ae.decode(latents) - x_test).abs().mean())
    constant = float((x_test - x_train.median(dim=0).values).abs().mean())
    return {
        "normalisation": kind,
        "lr_scale": lr_scale,
        "ae_l1": error,
        "constant_l1": constant,
        "ratio": error / constant,
        "latent_std": float(latents.std(dim=0).mean()),
        "latent_abs": float(latents.abs().mean()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("store", type=Path)
    parser.add_argument("--steps", type=int, default=wam.load_config(PRESET).train.steps)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    store = EpisodeStore.open(args.store, "r")
    config = wam.load_config(PRESET)
    train_ids, test_ids = split_episodes(store.n_episodes, config.data.val_fraction)
    train, test = (chunks(store, ids, config.horizon.action) for ids in (train_ids, test_ids))
    stats = compute_stats(store, config, train_ids)
    rows = [
        fit(train, test, stats, kind, lr_scale, args.steps, args.seed)
        for kind, lr_scale in (("min_max", 1.0), ("mean_std", 1.0), ("mean_std", 10.0))
    ]
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / f"action_autoencoder_fit_{args.store.stem}.json"
    out.write_text(json.dumps({"store": str(args.store), "steps": args.steps, "rows": rows}, indent=2) + "\n")
    print(f"{len(train)} training and {len(test)} held-out chunks, {args.steps} steps\n")
    print(
        "| action.normalization | action_ae_lr_scale | autoencoder L1 | best constant's L1 | ratio "
        "| latent std across chunks / latent size |"
    )
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['normalisation']} | {r['lr_scale']:g} | {r['ae_l1']:.4f} | {r['constant_l1']:.4f} "
            f"| {r['ratio']:.2f} | "
            f"{r['latent_std']:.4f} / {r['latent_abs']:.3f} |"
        )
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
