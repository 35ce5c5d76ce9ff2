"""Every malformed sweep file is one clear paragraph (file, key, expectation) and starts nothing.

Each fixture's first line reads `# expect: <text the error must contain>`.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from wam.sweep.commands import sweep

BAD = sorted((Path(__file__).parent / "fixtures" / "bad").glob("*.yaml"))


def expected(path: Path) -> str:
    first = path.read_text().splitlines()[0]
    assert first.startswith("# expect:"), f"{path}: the first line must be '# expect: ...'"
    return first.split("# expect:", 1)[1].strip()


def test_there_are_at_least_fifteen_bad_fixtures():
    assert len(BAD) >= 15


@pytest.mark.parametrize("path", BAD, ids=lambda p: p.stem)
@pytest.mark.parametrize("command", ["plan", "run"])
def test_bad_sweep_is_one_paragraph_and_runs_nothing(tmp_path, path, command):
    import ray

    store = tmp_path / "mlflow.db"
    result = CliRunner().invoke(sweep, [command, str(path), "--tracking-uri", f"sqlite:///{store}"])
    message = result.output.strip()
    assert result.exit_code == 2, message
    assert message.startswith("error: ") and "\n" not in message and "Traceback" not in message
    assert path.name in message, "the error must name the file"
    assert expected(path) in message
    assert not store.exists(), "nothing may be recorded for a bad sweep"
    assert not ray.is_initialized(), "no Ray (so no trial) may start for a bad sweep"
