"""A real MLflow sqlite store, filled exactly per the MLflow schema of wam.schema.

`log_sweep` writes a parent run (tags + plan.json) and one child run per trial (tags,
params, metrics with steps, terminal status); `log_latency` writes a `wam latency` run.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field

import pandas as pd
import pytest
from mlflow import MlflowClient
from mlflow.entities import Metric, Param

from wam import schema


@dataclass
class TrialSpec:
    """One planned trial and (unless `run` is False) the run that logged it."""

    variant: str
    task: str
    seed: int
    best: float | None = None  # success_rate_best, 0..1 (None: not logged)
    final: float | None = None  # success_rate_final
    study: str = ""
    hypothesis: str = ""
    status: str = "FINISHED"  # FINISHED / FAILED / RUNNING / KILLED
    failure: str = ""
    curve: list[tuple[int, float]] = field(default_factory=list)  # eval/success_rate (step, value)
    episodes: int | None = 50  # eval/episodes logged beside each curve point (None: not logged)
    heldout: list[tuple[int, float]] = field(default_factory=list)  # val/pos_mm_h (step, value)
    heldout_contact: list[tuple[int, float]] = field(default_factory=list)  # val/pos_mm_h_contact
    references: dict[str, float] = field(default_factory=dict)  # ref/<name>/pos_mm_h at step 0
    contact: float | None = None  # data/contact_fraction at step 0 (None: not logged)
    loss: list[tuple[int, float]] = field(default_factory=list)  # train/loss
    run: bool = True  # False: planned but never started (MISSING)
    policy: str = ""
    config_hash: str | None = None  # None: derived from the trial id (distinct configs); "": none

    @property
    def trial_id(self) -> str:
        return f"{self.study or 'main'}-{self.variant}-{self.task}-s{self.seed}"

    def plan_entry(self) -> dict:
        grid = {"policy.name": self.policy or self.variant, "seed": self.seed}
        return {
            "trial_id": self.trial_id,
            "variant": self.variant,
            "study": self.study,
            "hypothesis": self.hypothesis,
            "task": self.task,
            "seed": self.seed,
            "grid": grid,
            "config_hash": (
                hashlib.sha1(self.trial_id.encode()).hexdigest()[:12] if self.config_hash is None else self.config_hash
            ),
            "policy": self.policy or self.variant,
        }


def _experiment(client: MlflowClient, name: str, root) -> str:
    exp = client.get_experiment_by_name(name)
    if exp:
        return exp.experiment_id
    return client.create_experiment(name, artifact_location=(root / name).as_uri())


def log_trial(
    client: MlflowClient, exp_id: str, sweep: str, parent_id: str, spec: TrialSpec, preset: str, commit: str
) -> str:
    entry = spec.plan_entry()
    tags = {
        schema.PARENT_RUN: parent_id,
        schema.ROLE: schema.ROLE_TRIAL,
        schema.SWEEP: sweep,
        schema.TRIAL_ID: spec.trial_id,
        schema.VARIANT: spec.variant,
        schema.STUDY: spec.study,
        schema.HYPOTHESIS: spec.hypothesis,
        schema.TASK: spec.task,
        schema.SEED: str(spec.seed),
        schema.CONFIG_HASH: entry["config_hash"],
        schema.POLICY: entry["policy"],
        schema.GRID: json.dumps(entry["grid"]),
        schema.PRESET: preset,
        schema.VERSION: "0.1.0",
        schema.GIT_COMMIT: commit,
        schema.TASK_SETTING: "laptop",
    }
    if spec.failure:
        tags[schema.FAILURE] = spec.failure
    run = client.create_run(exp_id, tags=tags, run_name=spec.trial_id)
    rid, now = run.info.run_id, int(time.time() * 1000)
    metrics = [Metric(schema.SUCCESS_RATE, v, now, s) for s, v in spec.curve]
    metrics += [Metric(schema.EPISODES, spec.episodes, now, s) for s, _ in spec.curve if spec.episodes]
    metrics += [Metric(schema.TRAIN_LOSS, v, now, s) for s, v in spec.loss]
    metrics += [Metric(schema.val_metric(schema.HEADLINE_OFFLINE), v, now, s) for s, v in spec.heldout]
    metrics += [Metric(schema.val_metric("pos_mm_h_contact"), v, now, s) for s, v in spec.heldout_contact]
    metrics += [
        Metric(schema.ref_metric(name, schema.HEADLINE_OFFLINE), v, now, 0) for name, v in spec.references.items()
    ]
    if spec.contact is not None:
        metrics.append(Metric(schema.DEMO_CONTACT, spec.contact, now, 0))
    last = max([s for s, _ in spec.curve + spec.loss], default=0)
    for key, value in ((schema.SUCCESS_BEST, spec.best), (schema.SUCCESS_FINAL, spec.final)):
        if value is not None:
            metrics.append(Metric(key, value, now, last))
    params = [Param("policy.name", entry["policy"]), Param("train.seed", str(spec.seed))]
    client.log_batch(rid, metrics=metrics, params=params)
    if spec.status != "RUNNING":
        client.set_terminated(rid, status=spec.status)
    return rid


def log_sweep(
    client: MlflowClient,
    root,
    experiment: str,
    name: str,
    trials: list[TrialSpec],
    preset: str = "cpu_small",
    commit: str = "0123abc",
    plan: list | None = None,
    part: str | None = None,
    file_trials: int | None = None,
) -> str:
    """Parent run with plan.json listing every trial (or `plan`, written as given) + child runs
    of the trials with run=True; `part`: its PART tag, `file_trials` its SWEEP_TRIALS tag (None:
    none, as before the tags existed)."""
    exp_id = _experiment(client, experiment, root)
    parent = client.create_run(
        exp_id,
        run_name=f"sweep-{name}",
        tags={
            schema.ROLE: schema.ROLE_SWEEP,
            schema.SWEEP: name,
            schema.SWEEP_FILE: f"sweeps/{name}.yaml",
            schema.GIT_COMMIT: commit,
            schema.VERSION: "0.1.0",
            schema.PRESET: preset,
            **({} if part is None else {schema.PART: part}),
            **({} if file_trials is None else {schema.SWEEP_TRIALS: str(file_trials)}),
        },
    )
    pid = parent.info.run_id
    plan = [t.plan_entry() for t in trials] if plan is None else plan
    client.log_text(pid, json.dumps(plan), schema.PLAN_ARTIFACT)
    for spec in trials:
        if spec.run:
            log_trial(client, exp_id, name, pid, spec, preset, commit)
    client.set_terminated(pid, status="FINISHED")
    return pid


def log_latency(
    client: MlflowClient,
    root,
    experiment: str,
    policy: str,
    mean: float | None,
    std: float,
    device: str = "cpu",
    precision: str = "fp32",
    image_size: int = 96,
    runtime: str = "eager",
    driver: str | None = None,
) -> str:
    """A FINISHED latency run; `driver`: the process that timed it (its batch; None: untagged)."""
    exp_id = _experiment(client, experiment, root)
    tags = {schema.ROLE: schema.ROLE_LATENCY, schema.POLICY: policy, schema.DEVICE: device}
    run = client.create_run(exp_id, tags=tags | ({} if driver is None else {schema.DRIVER: driver}))
    params = dict(
        zip(
            schema.LATENCY_PARAMS,
            (precision, "1", str(image_size), "50", "10", f"test-{device}", "6 Euler steps", runtime),
        )
    )
    now = int(time.time() * 1000)
    metrics = [] if mean is None else [Metric(k, v, now, 0) for k, v in zip(schema.LATENCY_METRICS, (mean, std, mean))]
    client.log_batch(run.info.run_id, metrics=metrics, params=[Param(k, v) for k, v in params.items()])
    client.set_terminated(run.info.run_id, status="FINISHED")
    return run.info.run_id


def history_rows(
    values: dict[str, list[list[float]]], key: str, steps=(100, 200), task: str = "peg_insertion"
) -> pd.DataFrame:
    """Metric histories as collect.metric_histories returns them, in memory: {variant: [per seed:
    the value at each of `steps`]} of `key` on `task`; 20 rollouts beside each success-rate point."""
    rows = []
    for v, seeds in values.items():
        for s, per_step in enumerate(seeds):
            for step, value in zip(steps, per_step):
                rows.append({"trial_id": f"{task}-{v}-{s}", "task": task, "variant": v, "step": step})
                rows[-1].update(key=key, value=value)
                if key == schema.SUCCESS_RATE:
                    rows.append({**rows[-1], "key": schema.EPISODES, "value": 20.0})
    return pd.DataFrame(rows)


@pytest.fixture(scope="session")
def store(tmp_path_factory):
    """(client, tracking_uri, artifact root) of one sqlite store shared by the report tests."""
    root = tmp_path_factory.mktemp("mlflow")
    uri = f"sqlite:///{root / 'mlflow.db'}"
    return MlflowClient(tracking_uri=uri), uri, root


MAIN_CONTACT = {"peg_insertion": 0.0, "usb_insertion": 0.254}  # demonstration steps in contact


def _main_specs() -> list[TrialSpec]:
    """Main comparison on two tasks; usb/dp seed 2 FAILED (so that cell has n=2)."""
    best = {
        ("peg_insertion", "agile_wam"): (0.90, 0.92, 0.96),
        ("peg_insertion", "vita"): (0.70, 0.72, 0.72),
        ("peg_insertion", "dp"): (0.04, 0.06, 0.06),
        ("usb_insertion", "agile_wam"): (0.60, 0.62, 0.64),
        ("usb_insertion", "vita"): (0.66, 0.60, 0.62),
        ("usb_insertion", "dp"): (0.40, 0.44, None),
    }
    specs = []
    for (task, variant), values in best.items():
        for seed, b in enumerate(values):
            failed = b is None
            specs.append(
                TrialSpec(
                    variant,
                    task,
                    seed,
                    best=b,
                    final=None if failed else b - 0.02 * seed,
                    status="FAILED" if failed else "FINISHED",
                    failure="NonFiniteLossError: loss is nan at step 300" if failed else "",
                    curve=[] if failed else [(500, b / 2), (1000, b)],
                    loss=[(100, 1.0 + seed), (200, 0.5 + seed)],
                    heldout=[] if failed else [(500, 0.5 - 0.1 * b), (1000, 0.4 - 0.1 * b - 0.01 * seed)],
                    references={"const": 0.8, "nn": 0.3},
                    contact=MAIN_CONTACT[task],
                )
            )
    return specs


def _ablation_specs() -> list[TrialSpec]:
    """world_model: no_wm with seed 2 MISSING, vis_only RUNNING; horizon: same_h one seed."""
    hyp = {
        "no_wm": "Without L_vis and L_tac the enlarged latent is capacity only",
        "vis_only": "Predicting only the visual future gives incomplete supervision",
        "same_h": "The same horizon for vision and touch degrades performance",
    }
    specs = [
        TrialSpec(
            "no_wm", "peg_insertion", s, best=b, final=b, study="world_model", hypothesis=hyp["no_wm"], curve=[(500, b)]
        )
        for s, b in ((0, 0.80), (1, 0.84))
    ]
    specs.append(TrialSpec("no_wm", "peg_insertion", 2, study="world_model", hypothesis=hyp["no_wm"], run=False))
    specs.append(
        TrialSpec(
            "vis_only",
            "peg_insertion",
            0,
            study="world_model",
            hypothesis=hyp["vis_only"],
            status="RUNNING",
            curve=[(500, 0.5)],
        )
    )
    specs.append(
        TrialSpec(
            "same_h",
            "peg_insertion",
            0,
            best=0.86,
            final=0.8,
            study="horizon",
            hypothesis=hyp["same_h"],
            curve=[(500, 0.86)],
        )
    )
    return specs


@pytest.fixture(scope="session")
def paper_sweep(store):
    """The 'paper' sweep (experiment 'exp-paper') + latency runs; returns (specs, tracking uri)."""
    client, uri, root = store
    specs = _main_specs() + _ablation_specs()
    log_sweep(client, root, "exp-paper", "paper", specs, preset="cpu_small", commit="feedbee")
    for policy, mean, std in (("agile_wam", 10.35, 0.14), ("vita", 9.71, 0.11), ("dp", 408.59, 0.47)):
        log_latency(client, root, "exp-paper", policy, mean, std)
    return specs, uri
