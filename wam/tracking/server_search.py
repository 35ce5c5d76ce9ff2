"""Reading many runs from a tracking server: MLflow's REST search, in parallel, parsed from its JSON.

A search returns every run whole: its params, tags and latest metrics, ~150 values a trial run.
For a 2,000-run experiment on `wam server` over PostgreSQL that was 34 MB of JSON; the server
spent ~6 ms a run building it (~4 ms of it loading the run's rows through SQLAlchemy, all in one
server worker) and MlflowClient as long again turning the JSON into protobuf messages and those
into entities (benchmarks/tracking_scale.py, on a loaded 2-core VM). Here the same search is
split into PARTITIONS by the first hex digit of the run id (a uuid4: even parts), the parts are
requested by SEARCH_THREADS threads at once, so a server with several workers (`wam server
--workers`, default 4) builds them side by side, and the JSON is read straight into MLflow's
entities.

Credentials, retries and timeouts are MLflow's own (mlflow.utils.rest_utils.http_request with
the host credentials MlflowClient would use); a refusal (HTTP 401/403) is the same
TrackingError as any other call's (wam.tracking.store.refusal).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Any

from mlflow.entities import Metric, Param, Run, RunData, RunInfo, RunTag
from mlflow.exceptions import MlflowException
from mlflow.utils.credentials import get_default_host_creds
from mlflow.utils.rest_utils import http_request, verify_rest_response

from wam.tracking.store import refusal

SEARCH_ENDPOINT = "/api/2.0/mlflow/runs/search"
PARTITIONS = tuple("0123456789abcdef")
SEARCH_THREADS = 4


def run_from_json(run: dict[str, Any]) -> Run:
    """One run of a search's JSON answer (MLflow's REST schema) as MLflow's Run entity."""
    info, data = run["info"], run.get("data", {})
    end = info.get("end_time")
    return Run(
        RunInfo(
            run_id=info["run_id"],
            experiment_id=info["experiment_id"],
            user_id=info.get("user_id", ""),
            status=info["status"],
            start_time=int(info.get("start_time", 0)),
            end_time=None if end is None else int(end),
            lifecycle_stage=info.get("lifecycle_stage", "active"),
            artifact_uri=info.get("artifact_uri"),
            run_name=info.get("run_name"),
        ),
        RunData(
            metrics=[
                Metric(m["key"], float(m["value"]), int(m.get("timestamp", 0)), int(m.get("step", 0)))
                for m in data.get("metrics", [])
            ],
            params=[Param(p["key"], p.get("value", "")) for p in data.get("params", [])],
            tags=[RunTag(t["key"], t.get("value", "")) for t in data.get("tags", [])],
        ),
    )


class ServerSearch:
    """The active runs of one experiment on the tracking server at `uri` matching a filter."""

    def __init__(self, uri: str, experiment_id: str, page: int):
        self.uri, self.experiment_id, self.page = uri, experiment_id, page
        self.creds = get_default_host_creds(uri)

    def _request(self, body: dict[str, Any]) -> dict[str, Any]:
        try:
            response = http_request(self.creds, SEARCH_ENDPOINT, "POST", json=body)
            verify_rest_response(response, SEARCH_ENDPOINT)
        except MlflowException as exc:
            error = refusal(self.uri, "search_runs", exc)
            if error is None:
                raise
            raise error from None
        return response.json()

    def pages(self, filter_string: str) -> list[Run]:
        """Page after page of one search: all its runs."""
        runs: list[Run] = []
        token = None
        while True:
            body: dict[str, Any] = {
                "experiment_ids": [self.experiment_id],
                "filter": filter_string,
                "run_view_type": "ACTIVE_ONLY",
                "max_results": self.page,
            }
            if token:
                body["page_token"] = token
            answer = self._request(body)
            runs.extend(run_from_json(r) for r in answer.get("runs", []))
            token = answer.get("next_page_token")
            if not token:
                return runs

    def all(self, filter_string: str) -> list[Run]:
        """Every matching run, the PARTITIONS searched SEARCH_THREADS at a time (in no set order)."""
        where = f"{filter_string} and " if filter_string.strip() else ""
        parts = [f"{where}attributes.run_id LIKE '{digit}%'" for digit in PARTITIONS]
        with ThreadPoolExecutor(SEARCH_THREADS) as pool:
            found = pool.map(self.pages, parts)
            return [run for part in found for run in part]
