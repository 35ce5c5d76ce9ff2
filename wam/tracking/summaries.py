"""Summaries of an experiment's runs, read from its database in three SQL queries: the runs, the
tags asked for, the latest metrics asked for, where MLflow's search loads each run whole (~150
rows a trial run). `wam server` answers its summaries request with it (wam.tracking.server_app);
on an embedded sqlite store the sweep commands call it directly (wam.tracking.runs).

The tables are MLflow's own (its SQLAlchemy models of runs, tags and latest metrics), read
through the store's own sessions; only active runs are read.
"""

from __future__ import annotations

from typing import Any

from mlflow.store.tracking.dbmodels.models import SqlLatestMetric, SqlRun, SqlTag
from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore
from sqlalchemy import and_, exists, select


def read_summaries(
    store: SqlAlchemyStore,
    experiment_id: int,
    match_tags: dict[str, str],
    status: str | None,
    tags: list[str],
    metrics: list[str],
) -> list[dict[str, Any]]:
    """The active runs of `experiment_id` carrying every tag of `match_tags` (and `status`, if
    given), each with its tags among `tags` and its latest values of `metrics`, read through
    `store`'s own sessions: dicts of run_id, status, start_time (ms), tags {key: value} and
    metrics {key: latest value}."""
    query = select(SqlRun.run_uuid, SqlRun.status, SqlRun.start_time).where(
        SqlRun.experiment_id == experiment_id, SqlRun.lifecycle_stage == "active"
    )
    for key, value in match_tags.items():
        query = query.where(
            exists().where(and_(SqlTag.run_uuid == SqlRun.run_uuid, SqlTag.key == key, SqlTag.value == value))
        )
    if status is not None:
        query = query.where(SqlRun.status == status)
    selected = query.subquery()
    with store.ManagedSessionMaker() as session:
        runs = {
            run_id: {"run_id": run_id, "status": run_status, "start_time": start or 0, "tags": {}, "metrics": {}}
            for run_id, run_status, start in session.execute(select(selected))
        }
        ids = select(selected.c.run_uuid)
        if tags:
            rows = select(SqlTag.run_uuid, SqlTag.key, SqlTag.value).where(
                SqlTag.key.in_(tags), SqlTag.run_uuid.in_(ids)
            )
            for run_id, key, value in session.execute(rows):
                runs[run_id]["tags"][key] = value
        if metrics:
            rows = select(SqlLatestMetric.run_uuid, SqlLatestMetric.key, SqlLatestMetric.value).where(
                SqlLatestMetric.key.in_(metrics), SqlLatestMetric.run_uuid.in_(ids)
            )
            for run_id, key, value in session.execute(rows):
                runs[run_id]["metrics"][key] = value
    return list(runs.values())
