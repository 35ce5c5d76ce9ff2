"""index.md of a report: provenance, trial counts and every table/figure; failures listed."""

from __future__ import annotations

import datetime as dt
import re
from pathlib import Path

import pandas as pd

from wam import schema
from wam.report.build import Output, Report
from wam.report.collect import SweepRuns
from wam.report.tables import setting_note

_FAILED = ("FAILED", "KILLED")


def _tag(runs: SweepRuns, key: str, column: str | None = None) -> str:
    """Parent tag `key`; without one, the distinct values of the trials' `column`."""
    if runs.parent_tags.get(key):
        return runs.parent_tags[key]
    values = sorted(set(runs.trials[column].dropna())) if column else []
    return ", ".join(values) if values else "not recorded"


def simulated(trials: pd.DataFrame) -> pd.Series:
    """Per trial: does a simulator run its task (unknown, e.g. a trial never started: yes)."""
    return trials["simulated"].fillna(True).astype(bool) if "simulated" in trials else pd.Series(True, trials.index)


def status_counts(trials: pd.DataFrame) -> dict[str, int]:
    s = trials["status"]
    return {
        "planned": int(trials["planned"].sum()),
        "finished": int((s == "FINISHED").sum()),
        "failed": int(s.isin(_FAILED).sum()),
        "running": int(s.isin(("RUNNING", "SCHEDULED")).sum()),
        "missing": int((s == "MISSING").sum()),
        "unplanned": int((~trials["planned"].astype(bool)).sum()),
    }


def _trial_table(df: pd.DataFrame, with_reason: bool) -> list[str]:
    columns = ["trial", "variant", "study", "task", "seed", "status"] + (["reason"] if with_reason else [])
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for t in df.itertuples():
        status = f"{t.status} (reuses {t.reused_from})" if t.reused_from else t.status
        cells = [t.trial_id, t.variant, t.study or "(main)", t.task, t.seed, status]
        if with_reason:
            cells.append((t.failure or "no wam.failure tag").replace("|", "/").replace("\n", " "))
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return lines


def _unplanned_part(runs: SweepRuns, planned: int) -> str:
    """What a sweep run in parts has not planned yet: the newest parent run's count of the sweep
    file's whole plan (schema.SWEEP_TRIALS; absent before the tag existed) against `planned`."""
    whole = int(runs.parent_tags.get(schema.SWEEP_TRIALS) or 0)
    if whole <= planned:
        return ""
    file = runs.parent_tags.get(schema.SWEEP_FILE, "FILE")
    return (
        f" by the parts run so far, of the {whole} in the sweep file: {whole - planned} are in no part yet "
        f"(`wam sweep plan {file}` lists what is left to run)"
    )


def _header(runs: SweepRuns, counts: dict[str, int]) -> list[str]:
    name = runs.ref.name or runs.ref.experiment
    lines = [
        f"# Report: {name}",
        "",
        f"- Sweep: `{runs.ref.name or '(none: filtered runs)'}` (from {runs.ref.source})",
        f"- MLflow experiment: `{runs.ref.experiment}`",
        f"- Generated: {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M UTC}",
        f"- Git commit: `{_tag(runs, schema.GIT_COMMIT, 'git_commit')}`",
        f"- Preset: `{_tag(runs, schema.PRESET, 'preset')}`  (wam version {_tag(runs, schema.VERSION)})",
        f"- {setting_note(runs.trials)}",
        f"- Trials: {counts['planned']} planned{_unplanned_part(runs, counts['planned'])}; {counts['finished']} "
        f"finished, {counts['failed']} failed, {counts['running']} running, {counts['missing']} missing"
        + (f"; {counts['unplanned']} runs not in the plan" if counts["unplanned"] else ""),
    ]
    if not runs.has_plan:
        lines.append("- No plan.json (parent run) found: MISSING trials cannot be determined.")
    for task in sorted(set(runs.trials.loc[~simulated(runs.trials), "task"])):
        lines.append(
            f"- {task}: no simulator, so no closed-loop evaluation: its trials appear in the held-out "
            "tables only (success on the robot: `wam trials record`, Table II)"
        )
    commits = set(runs.trials["git_commit"].dropna())
    if len(commits) > 1:
        lines.append(f"- Trials ran at several commits: {', '.join(sorted(commits))}")
    return lines


def _problem_sections(trials: pd.DataFrame) -> list[str]:
    lines = []
    sections = [
        ("Failed trials", trials["status"].isin(_FAILED), True),
        ("Missing trials (planned, never started)", trials["status"] == "MISSING", False),
        ("Running trials (not in the tables yet)", trials["status"].isin(("RUNNING", "SCHEDULED")), False),
        (
            f"Finished without `{schema.SUCCESS_BEST}`",
            (trials["status"] == "FINISHED") & trials[schema.SUCCESS_BEST].isna() & simulated(trials),
            False,
        ),
        ("Runs not in the plan", ~trials["planned"].astype(bool), False),
        ("Reused runs (identical config hash: run once, as sweep:trial named)", trials["reused_from"] != "", False),
    ]
    for title, mask, reason in sections:
        if mask.any():
            lines += ["", f"## {title}", ""] + _trial_table(trials[mask], reason)
    return lines


_CONTENTS_LINE = re.compile(r"^- \*\*(?P<title>.+?)\*\*: (?P<links>.+)$")
_LINK = re.compile(r"\]\(([^)]+)\)")


def outputs_of_index(text: str, folder: Path) -> list[Output]:
    """The tables and figures an earlier index.md lists (its Contents lines and their sections),
    those whose files are all still in `folder`: what a report rebuilt from trials.csv keeps."""
    sections = {m.group(1): m.group(2).strip() for m in re.finditer(r"^## (.+?)\n(.*?)(?=^## |\Z)", text, re.M | re.S)}
    kept = []
    for line in text.splitlines():
        m = _CONTENTS_LINE.match(line)
        if not m or m["title"] not in sections:
            continue
        files = _LINK.findall(m["links"])
        if not files or not all((folder / f).is_file() for f in files):
            continue
        body = sections[m["title"]]
        image = next((f for f in files if f.endswith(".png")), None)
        if image:
            body = body.removeprefix(f"![{m['title']}]({image})").strip()
        kept.append(Output(m["title"], files, body))
    return kept


def write_index(report: Report, runs: SweepRuns) -> str:
    """Write index.md into the report folder; returns its text."""
    counts = status_counts(runs.trials)
    lines = _header(runs, counts) + [
        "",
        "Tables count only FINISHED trials; see the sections below for every trial that is not in them.",
        "",
        "## Contents",
        "",
    ]
    for out in report.outputs:
        lines.append(f"- **{out.title}**: " + ", ".join(f"[{f}]({f})" for f in out.files))
    lines.append("- **All trials** (tidy table): [trials.csv](trials.csv)")
    lines += [f"- {note}" for note in report.notes]
    for out in report.outputs:
        lines += ["", f"## {out.title}", ""]
        image = next((f for f in out.files if f.endswith(".png")), None)
        lines += [f"![{out.title}]({image})", "", out.caption] if image else [out.caption]
    lines += _problem_sections(runs.trials)
    text = "\n".join(lines) + "\n"
    (report.folder / "index.md").write_text(text)
    return text
