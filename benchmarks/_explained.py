"""Surviving mutants a reader has judged, kept with the code: benchmarks/explained_mutants.json.

Each entry names a mutant (its id), the change it makes (`Mutant.change`: the removed and added
lines) and what it is:
- "equivalent": it cannot change what a user or a caller sees, `why` says why;
- "killed_by_hand": a test kills it, but in code the engine cannot select tests for (it runs
  in a Ray worker, a subprocess or a test marked slow or cluster); `why` names that test.
A campaign's summary counts a survivor as explained only where its id and change both match
an entry: an edit that changes what the mutant does (its line) leaves the entry stale, and
the mutant unexplained until someone judges it again. An entry whose mutant is killed is
stale as well (the reason was wrong, or a new test made it so): the summary lists both kinds.
"""

from __future__ import annotations

import json
from pathlib import Path

KINDS = ("equivalent", "killed_by_hand")


def load(path: Path) -> dict[str, dict]:
    """id -> {"change", "kind", "why"}; a clear error for an entry without them."""
    if not path.exists():
        return {}
    entries = json.loads(path.read_text())
    for i, entry in enumerate(entries):
        missing = [k for k in ("id", "change", "kind", "why") if not entry.get(k)]
        if missing or entry["kind"] not in KINDS:
            raise SystemExit(
                f"{path}: entry {i} ({entry.get('id', '?')}): needs id, change, why and kind "
                f"({' or '.join(KINDS)}); missing or wrong: {', '.join(missing) or 'kind'}"
            )
    return {e["id"]: e for e in entries}


def fits(entry: dict | None, change: str) -> bool:
    """The entry judged this very change (the one place that says when an entry applies)."""
    return entry is not None and entry["change"] == change


def category(entry: dict | None, change: str, detected: bool) -> str:
    """ "detected", the entry's kind where it matches the surviving mutant's change, else "unexplained"."""
    if detected:
        return "detected"
    return entry["kind"] if fits(entry, change) else "unexplained"


def staleness(entry: dict | None, change: str, detected: bool) -> str | None:
    """Why an entry no longer fits its mutant (None: it fits, or there is none)."""
    if entry is None:
        return None
    if detected:
        return f"listed as {entry['kind']}, but the tests now detect it"
    return None if fits(entry, change) else "the mutant's change is no longer the one judged"
