"""Tracking writes that survive an outage of the tracking server.

A sweep's driver writes every run, metric, tag, status and checkpoint through a `BufferedClient`.
While the server answers, each write goes straight to it. When a write fails and the server
does not answer its /health probe either (a restart, a crash, a network cut), the write and
every later one go to the sweep's `Journal` instead, in order, and the trials keep training.
The driver tries to replay the journal every RETRY_S seconds; once every record reached the
server, writes go straight to it again.

Replay writes each record at most once and loses none:
- a run is created with a `wam.write_id` tag (a uuid the driver chose); replaying its creation
  first looks the tag up, so a creation that reached the server before the outage cut its
  answer off is found, not made twice;
- metric points carry their step and timestamp, and MLflow stores an identical point once;
  tags, params, statuses and artifact uploads are idempotent;
- a record is marked applied (`applied.jsonl`, with the server's run id for a creation) right
  after the server accepted it, so a driver killed during replay resumes after the last one.

A journal that outlives its sweep (the server stayed down) stays on disk beside the sweep,
`<store dir>/wam_sweeps/<sweep>/journal/`, and `wam sweep sync FILE` (or the next
`wam sweep run`) replays it. Layout of that folder:
    records.jsonl   one JSON object per line: {"seq", "op", "run", "args"}
    applied.jsonl   one per applied record: {"seq", "run_id"} (run_id: creations only)
    files/<seq>/    a copy of each buffered artifact (the original may be gone by replay)
"""

from __future__ import annotations

import json
import os
import shutil
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mlflow.entities import Metric, Param, RunTag
from mlflow.tracking import MlflowClient

from wam import schema

RETRY_S = 5.0  # s between replay attempts while the server is away
LOCAL_PREFIX = "pending-"  # run ids handed out while the server is away


class Unreachable(Exception):
    """The tracking server did not answer; what was being written is in the journal."""


@dataclass(frozen=True)
class PendingRun:
    """What `create_run` returns: the `.info.run_id` callers read, a server id or a local one."""

    run_id: str

    @property
    def info(self) -> PendingRun:
        return self


class Journal:
    """The ordered, durable log of writes that could not reach the server (module docstring)."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self._next_seq: int | None = None

    @property
    def records_path(self) -> Path:
        return self.folder / "records.jsonl"

    @property
    def applied_path(self) -> Path:
        return self.folder / "applied.jsonl"

    def records(self) -> list[dict[str, Any]]:
        return _read_lines(self.records_path)

    def applied(self) -> dict[int, str]:
        """seq -> server run id ('' for records that are not a creation) of every applied record."""
        return {int(line["seq"]): str(line.get("run_id", "")) for line in _read_lines(self.applied_path)}

    def pending(self) -> list[dict[str, Any]]:
        """The records not yet applied, in order."""
        done = self.applied()
        return [r for r in self.records() if int(r["seq"]) not in done]

    def __len__(self) -> int:
        return len(self.pending())

    def append(self, op: str, run: str, args: dict[str, Any], files: Sequence[Path] = ()) -> None:
        """Add one write; `files` are copied in first (their names are kept), so the record never
        points at a file that is gone."""
        if self._next_seq is None:
            records = self.records()
            self._next_seq = int(records[-1]["seq"]) + 1 if records else 0
        seq, self._next_seq = self._next_seq, self._next_seq + 1
        if files:
            stash = self.folder / "files" / str(seq)
            stash.mkdir(parents=True, exist_ok=True)
            for file in files:
                shutil.copy2(file, stash / Path(file).name)
        _append_line(self.records_path, {"seq": seq, "op": op, "run": run, "args": args})

    def mark_applied(self, seq: int, run_id: str = "") -> None:
        _append_line(self.applied_path, {"seq": seq, "run_id": run_id})

    def stash(self, seq: int) -> Path:
        return self.folder / "files" / str(seq)

    def clear(self) -> None:
        """Forget a journal whose every record was applied."""
        shutil.rmtree(self.folder, ignore_errors=True)
        self._next_seq = None


class BufferedClient:
    """The writes of an MlflowClient (create_run, log_batch, log_artifact, set_terminated) that
    go to `journal` while the server is away (module docstring); every other attribute is the
    client's own. `reachable()` says whether the server answers (wam.tracking.store.probe)."""

    def __init__(self, client: MlflowClient, journal: Journal, reachable: Callable[[], bool]):
        self._client, self.journal, self._reachable = client, journal, reachable
        self._next_try = 0.0
        self.buffering = len(journal) > 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self._client, name)

    # -- the writes ----------------------------------------------------------------------
    def create_run(self, experiment_id: str, tags: dict[str, str]) -> PendingRun:
        write_id = uuid.uuid4().hex
        args = {"experiment_id": experiment_id, "tags": {**tags, schema.WRITE_ID: write_id}}
        try:
            return PendingRun(self._write("create_run", "", args))
        except Unreachable:
            return PendingRun(LOCAL_PREFIX + write_id)

    def log_batch(
        self,
        run_id: str,
        metrics: Sequence[Metric] = (),
        params: Sequence[Param] = (),
        tags: Sequence[RunTag] = (),
    ) -> None:
        args = {
            "metrics": [[m.key, m.value, m.timestamp, m.step] for m in metrics],
            "params": [[p.key, p.value] for p in params],
            "tags": [[t.key, t.value] for t in tags],
        }
        self._write_or_keep("log_batch", run_id, args)

    def log_artifact(self, run_id: str, local_path: str, artifact_path: str | None = None) -> None:
        args = {"name": Path(local_path).name, "source": str(local_path), "artifact_path": artifact_path}
        self._write_or_keep("log_artifact", run_id, args, [Path(local_path)])

    def set_terminated(self, run_id: str, status: str) -> None:
        self._write_or_keep("set_terminated", run_id, {"status": status})

    # -- buffering and replay ------------------------------------------------------------
    def drain(self, force: bool = False) -> bool:
        """Replay the journal if the server answers (at most every RETRY_S unless `force`);
        True when nothing is left buffered."""
        if not self.buffering:
            return True
        if not force and time.monotonic() < self._next_try:
            return False
        self._next_try = time.monotonic() + RETRY_S
        if not self._reachable():
            return False
        try:
            replay(self._client, self.journal, self._reachable)
        except Unreachable:
            return False
        self.journal.clear()
        self.buffering = False
        return True

    def _write_or_keep(self, op: str, run: str, args: dict[str, Any], files: Sequence[Path] = ()) -> None:
        try:
            self._write(op, run, args, files)
        except Unreachable:
            pass

    def _write(self, op: str, run: str, args: dict[str, Any], files: Sequence[Path] = ()) -> str:
        """Apply one write now (the server's run id for a creation), or journal it and raise
        Unreachable. Once anything is journalled, later writes queue behind it until a replay."""
        if self.buffering and not self.drain():
            self.journal.append(op, run, args, files)
            raise Unreachable(op)
        try:
            return apply(self._client, op, run, args, Path(args["source"]).parent if files else None)
        except Exception:
            if self._reachable():
                raise  # the server answered: a real error (bad value, no permission), not an outage
            self.journal.append(op, run, args, files)
            self.buffering = True
            self._next_try = time.monotonic() + RETRY_S
            raise Unreachable(op) from None


def apply(client: MlflowClient, op: str, run: str, args: dict[str, Any], files: Path | None) -> str:
    """Write one journal record to the server; the run id it created ('' for other writes).
    `files`: the folder holding the artifact a log_artifact record names."""
    if op == "create_run":
        tags = args["tags"]
        found = client.search_runs(
            [args["experiment_id"]], f"tags.`{schema.WRITE_ID}` = '{tags[schema.WRITE_ID]}'", max_results=1
        )
        if found:
            return found[0].info.run_id
        return client.create_run(args["experiment_id"], tags=tags).info.run_id
    if op == "log_batch":
        client.log_batch(
            run,
            metrics=[Metric(k, v, t, s) for k, v, t, s in args["metrics"]],
            params=[Param(k, v) for k, v in args["params"]],
            tags=[RunTag(k, v) for k, v in args["tags"]],
        )
    elif op == "log_artifact":
        assert files is not None, "a log_artifact record comes with its file"
        client.log_artifact(run, str(files / args["name"]), args["artifact_path"])
    elif op == "set_terminated":
        client.set_terminated(run, args["status"])
    else:
        raise ValueError(f"journal record of unknown kind {op!r}")
    return ""


def replay(client: MlflowClient, journal: Journal, reachable: Callable[[], bool]) -> int:
    """Apply every pending record in order (local run ids mapped to the server's); the number
    applied. Unreachable if the server goes away again (what was applied stays applied); an
    error the server answered with (no permission, a bad value) is raised as it is."""
    applied = journal.applied()
    ids = {_local_id(r): applied.get(int(r["seq"]), "") for r in journal.records() if r["op"] == "create_run"}
    count = 0
    for record in journal.pending():
        seq = int(record["seq"])
        try:
            created = apply(
                client, record["op"], ids.get(record["run"], record["run"]), record["args"], journal.stash(seq)
            )
        except Exception as exc:
            if reachable():
                raise
            raise Unreachable(f"replay stopped at record {seq}: {exc}") from None
        if record["op"] == "create_run":
            ids[_local_id(record)] = created
        journal.mark_applied(seq, created)
        count += 1
    return count


def _local_id(record: dict[str, Any]) -> str:
    """The run id the driver handed out for a buffered creation."""
    return LOCAL_PREFIX + record["args"]["tags"][schema.WRITE_ID]


def _read_lines(path: Path) -> list[dict[str, Any]]:
    """The JSON lines of `path` ([] when absent); a last line cut off by a crash is skipped."""
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def _append_line(path: Path, data: dict[str, Any]) -> None:
    """Append one JSON line and force it to disk: a record must outlive a killed driver."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as f:
        f.write(json.dumps(data, sort_keys=True) + "\n")
        f.flush()
        os.fsync(f.fileno())
