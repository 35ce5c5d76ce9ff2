"""The MLflow schema: every tag, metric and artifact name that a writer (sweep tracking,
`wam train --tracking-uri`, `wam latency`), the reader (wam.report) and the tests share.

Runs
- sweep parent run: tags ROLE=SWEEP, SWEEP, SWEEP_FILE, GIT_COMMIT, VERSION, PRESET, DRIVER
  (host:pid of the driving process), PART (PART_ALL, or the part it ran: "task=peg_insertion
  seed=0,1"), SWEEP_TRIALS (how many trials the sweep file's whole plan holds, a part's run
  too), and at the end N_FINISHED / N_FAILED; artifact PLAN_ARTIFACT (a JSON list of
  every trial planned by this run: trial_id, variant, study, hypothesis, task, seed, grid,
  config_hash, policy; a part's run lists the part's trials).
- trial run (child of its sweep, or stand-alone from `wam train`): tags ROLE=TRIAL and the
  TRIAL_TAGS below; params = the flattened resolved config; metrics with their training
  step; artifacts CONFIG_ARTIFACT, checkpoints/<deployable>.pt, videos/.
- every run a sweep's driver creates: WRITE_ID (wam.tracking.journal).
- latency run: tags ROLE=LATENCY, POLICY, DEVICE; params LATENCY_PARAMS; metrics
  LATENCY_METRICS.

Metrics (all carry the training step)
- train/...: TRAIN_LOSS, train/loss_<term> (every term of the policy), GRAD_NORM, LR,
  STEPS_PER_S, TRAIN_ACTION_L1; VAL_LOSS on held-out episodes.
- closed loop, at each evaluation: SUCCESS_RATE, EPISODE_LENGTH, EPISODES (n rollouts),
  SUCCESS_RATE_BEST (running best); at the end SUCCESS_BEST and SUCCESS_FINAL.
- held out, at each evaluation: val/<offline metric> (wam.evaluate.offline.OFFLINE_METRICS);
  the reference predictors' values once, at step 0: ref/<predictor>/<offline metric>.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field


def now_ms() -> int:
    """MLflow's timestamps: milliseconds since the epoch (a metric point's, a run's times)."""
    return int(time.time() * 1000)


@dataclass(frozen=True)
class MetricPoint:
    """The metrics of one training step, and when they were taken (ms since the epoch)."""

    step: int
    values: dict[str, float]
    timestamp_ms: int = field(default_factory=now_ms)


# ---- tags -------------------------------------------------------------------------------
ROLE, ROLE_SWEEP, ROLE_TRIAL, ROLE_LATENCY = "wam.role", "sweep", "trial", "latency"
SWEEP, SWEEP_FILE, DRIVER = "wam.sweep", "wam.sweep_file", "wam.driver"
TRIAL_ID, VARIANT, STUDY, HYPOTHESIS = "wam.trial_id", "wam.variant", "wam.study", "wam.hypothesis"
TASK, TASK_SETTING, SEED, GRID = "wam.task", "wam.task_setting", "wam.seed", "wam.grid"
ROBOT_OUTCOME = "wam.robot."  # + task: a trial's success on a real robot, JSON {"successes", "episodes", ...}
SIMULATED = "wam.simulated"  # "false" for a task no simulator runs (a robot's store): no closed-loop evaluation
CONFIG_HASH, POLICY, PRESET = "wam.config_hash", "wam.policy", "wam.preset"
VERSION, GIT_COMMIT, DEVICE = "wam.version", "wam.git_commit", "wam.device"
FAILURE, RETRIES, LAST_ERROR = "wam.failure", "wam.retries", "wam.last_error"
N_FINISHED, N_FAILED = "wam.n_finished", "wam.n_failed"
SEARCH, OPTUNA_VERSION = "wam.search", "wam.optuna_version"
PART, PART_ALL = "wam.part", "all"  # which trials of its sweep a parent run planned (wam.sweep.runner.Part)
SWEEP_TRIALS = "wam.sweep_trials"  # trials in the sweep file's whole plan when the parent run started
PARENT_RUN, RUN_NAME = "mlflow.parentRunId", "mlflow.runName"
WRITE_ID = (
    "wam.write_id"  # a uuid the driver gives each run it creates: a replayed creation finds it (wam.tracking.journal)
)

# ---- artifacts --------------------------------------------------------------------------
PLAN_ARTIFACT, CONFIG_ARTIFACT = "plan.json", "config.yaml"
# The fields of one planned trial in PLAN_ARTIFACT (wam.sweep.expand.Trial writes them, wam.report reads them).
PLAN_FIELDS = ("trial_id", "variant", "study", "hypothesis", "task", "seed", "grid", "config_hash", "policy")

# ---- metrics ----------------------------------------------------------------------------
TRAIN_PREFIX, EVAL_PREFIX, VAL_PREFIX, REF_PREFIX = "train/", "eval/", "val/", "ref/"
TRAIN_LOSS, GRAD_NORM = f"{TRAIN_PREFIX}loss", f"{TRAIN_PREFIX}grad_norm"
LR, STEPS_PER_S, TRAIN_ACTION_L1 = f"{TRAIN_PREFIX}lr", f"{TRAIN_PREFIX}steps_per_s", f"{TRAIN_PREFIX}action_l1"
VAL_LOSS = f"{VAL_PREFIX}loss"
SUCCESS_RATE, EPISODE_LENGTH = f"{EVAL_PREFIX}success_rate", f"{EVAL_PREFIX}episode_length"
EPISODES, SUCCESS_RATE_BEST = f"{EVAL_PREFIX}episodes", f"{EVAL_PREFIX}success_rate_best"
SUCCESS_BEST, SUCCESS_FINAL = "success_rate_best", "success_rate_final"
SUCCESS_SUMMARIES = (SUCCESS_BEST, SUCCESS_FINAL)
# Share of the store's demonstration steps in contact (tared |force field| > signals.CONTACT_N),
# logged once per trial: a touch-based comparison means little where it is ~0.
DEMO_CONTACT = "data/contact_fraction"

# Held-out (offline) metrics of wam.evaluate.offline: action groups x spans, the position error
# split by contact phase; the reference predictors; the one the report leads with.
OFFLINE_GROUPS, OFFLINE_SPANS, OFFLINE_PHASES = ("pos_mm", "rot_deg"), ("h", "H"), ("free", "contact")
OFFLINE_METRICS = tuple(f"{g}_{s}" for g in OFFLINE_GROUPS for s in OFFLINE_SPANS) + tuple(
    f"pos_mm_h_{p}" for p in OFFLINE_PHASES
)
REFERENCE_PREDICTORS = ("const", "nn")
HEADLINE_OFFLINE = "pos_mm_h"
# The report's held-out tables: the headline over all held-out steps, then over those in contact,
# where touch decides (a policy that reads touch errs less there; VITA's error is the floor without)
HELDOUT_TABLES = (HEADLINE_OFFLINE, "pos_mm_h_contact")

LATENCY_PARAMS = ("precision", "batch_size", "image_size", "n_runs", "warmup", "device_name", "inference", "runtime")
LATENCY_EAGER = ("", "eager")  # runtime param of the PyTorch eager runs (runs older than the param: "")
LATENCY_MEAN, LATENCY_STD, LATENCY_MEDIAN = "latency_ms_mean", "latency_ms_std", "latency_ms_median"
LATENCY_METRICS = (LATENCY_MEAN, LATENCY_STD, LATENCY_MEDIAN)


def loss_metric(term: str) -> str:
    """train/loss_<term>, the unweighted value of one loss term."""
    return f"{TRAIN_LOSS}_{term}"


def val_metric(name: str) -> str:
    """val/<name>: an offline metric of the policy on held-out episodes."""
    return f"{VAL_PREFIX}{name}"


def ref_metric(predictor: str, name: str) -> str:
    """ref/<predictor>/<name>: the same metric of a reference predictor (const, nn, ...)."""
    return f"{REF_PREFIX}{predictor}/{name}"
