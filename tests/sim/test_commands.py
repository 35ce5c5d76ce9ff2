"""`wam demos collect` and `wam eval` through the real CLI entry point (click's runner)."""

from __future__ import annotations

import json

import numpy as np
from click.testing import CliRunner

from wam import make_policy
from wam.checkpoint import save_checkpoint
from wam.cli import main
from wam.data.store import EpisodeStore, data_layout
from wam.sim.demos import store_attrs

from .conftest import TINY_POLICY, tiny_config

TINY_EVAL = ("--task", "peg_insertion", "--image-size", "32", "--episodes", "2")


def wam(*args: str):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_zero_policy_fails_and_expert_succeeds(tmp_path):
    zero = wam(
        "eval", "--policy", "zero", *TINY_EVAL, "--max-steps", "30", "--batch", "2", "--json", tmp_path / "z.json"
    )
    expert = wam("eval", "--expert", *TINY_EVAL, "--json", tmp_path / "e.json")
    assert zero.exit_code == 0 and expert.exit_code == 0, zero.output + expert.output
    zero_rate = json.loads((tmp_path / "z.json").read_text())["success_rate"]
    expert_rate = json.loads((tmp_path / "e.json").read_text())["success_rate"]
    assert zero_rate == 0.0 and expert_rate >= 0.5, (zero.output, expert.output)
    assert "success" in expert.output


def test_collect_writes_a_store(tmp_path):
    out = tmp_path / "demos.zarr"
    result = wam(
        "demos",
        "collect",
        "--task",
        "peg_insertion",
        "--episodes",
        "1",
        "--out",
        out,
        "--workers",
        "1",
        "--image-size",
        "32",
        "--no-progress",
    )
    assert result.exit_code == 0, result.output
    assert "1 episodes (1 new)" in result.output and "discarded" in result.output
    assert EpisodeStore.open(out, "r").attrs["image_size"] == 32


def test_bad_input_is_one_paragraph_and_exit_2(tmp_path):
    unknown = wam("eval", "--expert", "--task", "no_such_task")
    assert unknown.exit_code == 2 and "peg_insertion" in unknown.stderr and "Traceback" not in unknown.output
    attrs = {**store_attrs(tiny_config(), 0.0), "task": "usb"}
    store = EpisodeStore.create(tmp_path / "usb.zarr", attrs)
    store.append_episode({k: np.zeros((2, *s), d) for k, (s, d) in data_layout(attrs).items()}, seed=0)
    foreign = wam(
        "demos",
        "collect",
        "--task",
        "peg_insertion",
        "--episodes",
        "2",
        "--image-size",
        "32",
        "--out",
        tmp_path / "usb.zarr",
        "--no-progress",
    )
    assert foreign.exit_code == 2 and "usb.zarr" in foreign.stderr and "task" in foreign.stderr
    config = tiny_config(*TINY_POLICY, "action.dim=6")
    save_checkpoint(
        tmp_path / "a6.pt", {"config": config.to_dict(), "step": 0, "policy": make_policy(config).state_dict()}
    )
    mismatch = wam("eval", tmp_path / "a6.pt", "--episodes", "1")
    assert mismatch.exit_code == 2 and "action (6,)" in mismatch.stderr and "action (7,)" in mismatch.stderr
    both = wam("eval", tmp_path / "a6.pt", "--batch", "2", "--workers", "3")
    assert both.exit_code == 2 and "--batch 2" in both.stderr and "--workers 3" in both.stderr
    missing = wam("eval", tmp_path / "nothing.pt")
    assert missing.exit_code == 2 and "nothing.pt" in missing.stderr
    neither = wam("eval")
    assert neither.exit_code == 2 and "CHECKPOINT" in neither.stderr
    held_expert = wam("eval", "--expert", "--hold-touch", *TINY_EVAL)
    assert held_expert.exit_code == 2 and "--hold-touch applies to a CHECKPOINT" in held_expert.stderr
    nowhere = wam("demos", "collect", "--task", "peg_insertion", "--episodes", "2")
    assert nowhere.exit_code == 2 and "Missing option '--out'" in nowhere.stderr  # nothing collected


def test_help():
    for command in (("demos", "collect"), ("eval",)):
        result = wam(*command, "--help")
        assert result.exit_code == 0 and "--workers" in result.output
    options = " ".join(wam("demos", "collect", "--help").output.split())
    assert "most). [default: 1; x>=1]" in options  # --workers: one simulator process unless asked
    assert "[default: 0.0; x>=0.0]" in options  # --noise: the expert as it is
    assert "--progress / --no-progress [default: progress]" in options  # a bar unless told not to


def test_eval_and_collect_print_no_pybullet_banner(tmp_path):
    """pybullet prints 'pybullet build time: ...' on descriptor 2 when it is first imported;
    wam.sim.engine imports it with that descriptor closed, in the CLI and in the worker pool's
    forkserver alike."""
    import subprocess
    import sys

    commands = [
        ["eval", "--expert", "--task", "peg_insertion", "--image-size", "16", "--episodes", "2", "--workers", "2"],
        ["demos", "collect", "--task", "peg_insertion", "--image-size", "16", "--episodes", "1"]
        + ["--out", str(tmp_path / "d.zarr"), "--no-progress"],
    ]
    for args in commands:
        done = subprocess.run(
            [sys.executable, "-m", "wam.cli", *args, "--set", "task.max_steps=3"], capture_output=True, text=True
        )
        assert "pybullet build time" not in done.stdout + done.stderr, (args, done.stderr)
        assert done.returncode in (0, 1), done.stderr  # 1: an expert cut off after 3 steps fails to collect
