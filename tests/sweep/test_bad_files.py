"""Every malformed sweep file is one clear paragraph (file, key, expectation) and starts nothing.

Each fixture's first line reads `# expect: <text the error must contain>`.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from wam.config import Section
from wam.sweep.commands import sweep
from wam.sweep.spec import _validate
from wam.sweep.yamlfile import SweepError

BAD = sorted((Path(__file__).parent / "fixtures" / "bad").glob("*.yaml"))


def expected(path: Path) -> str:
    first = path.read_bytes().splitlines()[0].decode("ascii")  # the rest of a fixture may be any bytes
    assert first.startswith("# expect:"), f"{path}: the first line must be '# expect: ...'"
    return first.split("# expect:", 1)[1].strip()


def test_there_are_at_least_fifteen_bad_fixtures():
    assert len(BAD) >= 15


def test_planning_a_thousand_trials_takes_seconds(tmp_path):
    import time

    path = tmp_path / "big.yaml"
    path.write_text(
        "name: big\nbase: cpu_small\ntasks: [synthetic]\nseeds: [0, 1, 2, 3]\n"
        "grid: {train.lr: [" + ", ".join(f"{1e-4 * (i + 1):.6f}" for i in range(250)) + "]}\n"
    )
    start = time.perf_counter()
    result = CliRunner().invoke(sweep, ["plan", str(path), "--tracking-uri", f"sqlite:///{tmp_path / 'm.db'}"])
    elapsed = time.perf_counter() - start
    assert result.exit_code == 0, result.output
    assert "1000 planned" in result.output and elapsed < 10, elapsed


@pytest.mark.parametrize("path", BAD, ids=lambda p: p.stem)
@pytest.mark.parametrize("command", ["plan", "run"])
def test_bad_sweep_is_one_paragraph_and_runs_nothing(tmp_path, path, command):
    import ray

    store = tmp_path / "mlflow.db"
    result = CliRunner().invoke(sweep, [command, str(path), "--tracking-uri", f"sqlite:///{store}"])
    message = result.output.strip()
    assert result.exit_code == 2, message
    assert message.startswith(f"sweep {command}: error: ") and "\n" not in message and "Traceback" not in message
    assert path.name in message, "the error must name the file"
    assert expected(path) in message
    assert ("more problem(s)" in message) == ("more problem(s)" in expected(path)), (
        "only a file with several problems says so"
    )
    assert not store.exists(), "nothing may be recorded for a bad sweep"
    assert not ray.is_initialized(), "no Ray (so no trial) may start for a bad sweep"


def test_the_boundaries_of_the_rules_are_accepted(tmp_path):
    """The smallest valid values: a one-trial search over a log dimension with low < 1, an int
    and a one-choice categorical dimension, one training step, no evaluation episodes, a
    trial limit equal to the number of trials, one timed latency call without warm-up; an
    ablation file of one variant with a one-letter hypothesis."""
    path = tmp_path / "edge.yaml"
    path.write_text(
        "name: edge\nbase: cpu_small\ntasks: [synthetic]\nbudget: {steps: 1, eval_episodes: 0}\nmax_trials: 1\n"
        "latency: {runs: 1, warmup: 0}\n"
        "search:\n  n_trials: 1\n  space:\n"
        "    train.lr: {type: float, low: 1.0e-4, high: 0.5, log: true}\n"
        "    train.batch_size: {type: int, low: 2, high: 4}\n"
        "    model.pairing: {type: categorical, choices: [linear]}\n"
    )
    result = CliRunner().invoke(sweep, ["plan", str(path), "--tracking-uri", f"sqlite:///{tmp_path / 'm.db'}"])
    assert result.exit_code == 0, result.output
    (tmp_path / "one.yaml").write_text("study: one\nvariants:\n  only: {hypothesis: h, delta: {loss.vis: 0.5}}\n")
    (tmp_path / "from_one.yaml").write_text("name: from_one\nbase: cpu_small\nvariants: [{from: one.yaml}]\n")
    result = CliRunner().invoke(
        sweep, ["plan", str(tmp_path / "from_one.yaml"), "--tracking-uri", f"sqlite:///{tmp_path / 'm.db'}"]
    )
    assert result.exit_code == 0 and "only.peg_insertion.s0" in result.output, result.output


class _Depth(Section):
    depth: int = 0


class _Item(Section):
    inner: _Depth = _Depth()
    size: int = 0


class _Root(Section):
    items: dict[str, _Item] = {}
    rows: list[_Item] = []


@pytest.mark.parametrize(
    ("data", "offered"),
    [
        ({"items": {"any name": {"inner": {"bogus": 1}}}}, "depth"),  # past a dict's key
        ({"rows": [{}, {"inner": {"bogus": 1}}]}, "depth"),  # past a list's index
        ({"rows": [{"bogus": 1}]}, "inner, size"),
    ],
)
def test_an_unknown_key_is_offered_the_keys_of_the_section_it_is_in(tmp_path, data, offered):
    with pytest.raises(SweepError, match=f"unknown key 'bogus'; expected one of: {offered}\\."):
        _validate(_Root, data, tmp_path / "nested.yaml", {})
