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

Where only a few tags of each run are needed (`wam sweep plan` and `status`), `wam server`
answers a summaries read instead (wam.tracking.server_app: three SQL queries, not whole runs);
`ServerSearch.summaries` is None on a server without it, and the caller searches.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Any

from mlflow.entities import Metric, Param, Run, RunData, RunInfo, RunTag
from mlflow.exceptions import MlflowException
from mlflow.utils.credentials import get_default_host_creds
from mlflow.utils.rest_utils import http_request, verify_rest_response

from wam.tracking.server_app import SUMMARIES_PATH
from wam.tracking.store import refusal

SEARCH_ENDPOINT = "/api/2.0/mlflow/runs/search"
NOT_SERVED = 404  # a plain `mlflow server` has no SUMMARIES_PATH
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

    def _request(self, body: dict[str, Any], endpoint: str = SEARCH_ENDPOINT) -> dict[str, Any] | None:
        """The JSON answer of a POST of `body` to `endpoint`; None where the server does not
        serve `endpoint` (HTTP 404)."""
        try:
            response = http_request(self.creds, endpoint, "POST", json=body)
            if endpoint != SEARCH_ENDPOINT and response.status_code == NOT_SERVED:
                return None
            verify_rest_response(response, endpoint)
        except MlflowException as exc:
            error = refusal(self.uri, "search_runs" if endpoint == SEARCH_ENDPOINT else "read_run_summaries", exc)
            if error is None:
                raise
            raise error from None
        return response.json()

    def summaries(
        self, match_tags: dict[str, str], status: str | None, tags: list[str], metrics: list[str]
    ) -> list[dict[str, Any]] | None:
        """The experiment's active runs carrying `match_tags` (and `status`), each a dict of
        run_id, status, start_time (ms), its `tags` and the latest values of its `metrics`
        (wam.tracking.server_app); None on a server that does not serve summaries."""
        body = {"experiment_id": self.experiment_id, "match_tags": match_tags, "tags": tags, "metrics": metrics}
        if status is not None:
            body["status"] = status
        answer = self._request(body, SUMMARIES_PATH)
        return None if answer is None else answer["runs"]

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
            assert answer is not None, "every MLflow server serves its search"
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
