"""Which of a mutant's selected tests to run first: the ones that killed mutants before.

A killed mutant stops at its first failing test (pytest -x), so its cost is the time of the
tests run before the one that fails. Coverage says which tests can fail, not which will;
what killed the mutants already run says it better. `Killers.order` puts first
- the test that killed this very mutant in an earlier campaign (`history`, from the logs:
  mutant ids name their scope and rank, so they match across runs),
- then the tests that killed other mutants of its statement, of its scope (the function or
  constant: `Mutant.place` without operator and rank) and of its file in this campaign,
  most kills first at each level in turn,
and leaves the rest in the order they came (the Selector's). Only the order changes: a
mutant runs the same tests, and one that survives runs them all, so no verdict depends on it.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Iterable
from pathlib import Path

from _mutants import Mutant


def _levels(mutant: Mutant) -> tuple[str, str, str]:
    """The statement, the scope and the file of `mutant`, narrowest first."""
    scope = mutant.place.rsplit(":", 2)[0]
    return (f"{mutant.path}:{mutant.statement_line}", f"{mutant.path}:{scope}", mutant.path)


def history(logs: Iterable[Path]) -> dict[str, str]:
    """mutant id -> the test that killed it, from campaign logs (.jsonl), later logs winning."""
    found: dict[str, str] = {}
    for log in logs:
        for line in log.read_text().splitlines():
            record = json.loads(line)
            if record.get("killer"):
                found[record["id"]] = record["killer"]
    return found


class Killers:
    """record(mutant, test) after each kill; order(mutant, tests) -> the same tests, likeliest killer first."""

    def __init__(self, earlier: dict[str, str] | None = None, learn: bool = True):
        self.earlier = dict(earlier or {})
        self.learn = learn
        self.kills: Counter[tuple[str, str]] = Counter()  # (level, test) -> mutants it killed there

    def record(self, mutant: Mutant, test: str) -> None:
        if self.learn:
            for level in _levels(mutant):
                self.kills[(level, test)] += 1

    def order(self, mutant: Mutant, tests: list[str]) -> list[str]:
        own = self.earlier.get(mutant.id)
        levels = _levels(mutant)
        rank = {t: i for i, t in enumerate(tests)}
        return sorted(tests, key=lambda t: (t != own, *(-self.kills[(level, t)] for level in levels), rank[t]))
