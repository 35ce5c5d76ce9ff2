"""benchmarks/mutation.py applies every mutant to the sources as they were when the campaign
read them: editing the checkout while a campaign runs must not mix versions (a mutant's
offsets applied to an edited file corrupt it, and every test then fails: false kills)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import mutation  # noqa: E402


def test_mutants_and_copies_use_the_snapshot_taken_when_the_campaign_started(tmp_path, monkeypatch):
    repo = tmp_path / "repo"
    (repo / "pkg").mkdir(parents=True)
    (repo / "pkg" / "m.py").write_text("LIMIT = 3\n")
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    subprocess.run(["git", "-C", str(repo), "add", "."], check=True)
    monkeypatch.setattr(mutation, "ROOT", repo)
    monkeypatch.setattr(mutation, "_SNAPSHOT", {})
    [mutant] = [m for m in mutation.mutants("pkg/m.py", mutation.source("pkg/m.py")) if m.operator == "number"]
    (repo / "pkg" / "m.py").write_text("# edited while the campaign runs\nLIMIT = 30\n")
    copy = mutation.make_copy(tmp_path / "copy")
    assert (copy / "pkg" / "m.py").read_text() == "LIMIT = 3\n"
    assert mutant.apply(mutation.source("pkg/m.py")) == "LIMIT = 4\n"
