"""The seven hand-planted bugs of benchmarks/mutation.py --planted still apply to the code:
each pattern occurs exactly once in its file (a reformat or a refactor must update them, or
the check would silently test nothing)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from mutation import PLANTED  # noqa: E402


@pytest.mark.parametrize("path, old, new, name", PLANTED, ids=[p[3] for p in PLANTED])
def test_each_planted_bug_applies_exactly_once(path, old, new, name):
    assert (ROOT / path).read_text().count(old) == 1, f"{name}: {old!r} must occur exactly once in {path}"
    assert old != new
