"""The app `wam server` runs in `mlflow server`: MLflow's tracking server (with `--auth`, its
basic-auth app) and one read MLflow lacks, the summaries of an experiment's runs.

`wam sweep plan` needs, of every trial run of an experiment, its status and config hash;
`wam sweep status` its trial id, failure reason and driver too: 4 tags and a status of the
~150 values a trial run holds. MLflow's search can only return runs whole, and building them
cost the server 7-8 ms of CPU a run (SQLAlchemy loading each run's params, tags and latest
metrics, then the JSON): 42 s of server CPU for one plan of a 5,000-run experiment on
PostgreSQL (benchmarks/tracking_scale.py). POST SUMMARIES_PATH answers with three SQL
queries instead (wam.tracking.summaries: the runs, the tags asked for, the latest metrics
asked for):

    request  {"experiment_id": "3", "match_tags": {"wam.role": "trial"}, "status": "FINISHED",
              "tags": ["wam.config_hash", ...], "metrics": ["train/steps_per_s"]}
    answer   {"runs": [{"run_id": ..., "status": ..., "start_time": ms, "tags": {key: value},
               "metrics": {key: latest value}}, ...]}   (active runs only; "status" optional)

On a basic-auth server the read needs read permission on the experiment, checked by MLflow's
own validator of experiment reads. The apps are registered for `mlflow server --app-name` as
"wam" and "wam-basic-auth" (pyproject.toml, entry points "mlflow.app"). A client on a plain
`mlflow server` gets 404 there and falls back to the search (wam.tracking.server_search).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from flask import Flask, Response

SUMMARIES_PATH = "/api/2.0/wam/runs/summaries"
APP_NAMES = {False: "wam", True: "wam-basic-auth"}  # by whether basic-auth is on


def _bad_request(message: str) -> tuple[Response, int]:
    from flask import jsonify

    return jsonify({"error_code": "INVALID_PARAMETER_VALUE", "message": message}), 400


def _strings(body: dict[str, Any], key: str) -> list[str] | None:
    value = body.get(key, [])
    if not isinstance(value, list) or not all(isinstance(item, str) for item in value):
        return None
    return value


def summaries() -> Response | tuple[Response, int]:
    """The Flask view of SUMMARIES_PATH (the request and answer are in the module's docstring)."""
    from flask import jsonify, request
    from mlflow.server.handlers import _get_tracking_store
    from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore

    from wam.tracking.summaries import read_summaries

    body = request.get_json(silent=True)
    if not isinstance(body, dict):
        return _bad_request("expected a JSON object")
    experiment_id, status, match = body.get("experiment_id"), body.get("status"), body.get("match_tags", {})
    tags, metrics = _strings(body, "tags"), _strings(body, "metrics")
    if not isinstance(experiment_id, str) or not experiment_id.isdigit():
        return _bad_request("experiment_id: expected an experiment id (a string of digits)")
    if status is not None and not isinstance(status, str):
        return _bad_request("status: expected a run status such as 'FINISHED'")
    if not isinstance(match, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in match.items()):
        return _bad_request("match_tags: expected an object of tag keys to values")
    if tags is None or metrics is None:
        return _bad_request("tags and metrics: expected lists of keys")
    store = _get_tracking_store()
    if not isinstance(store, SqlAlchemyStore):
        message = f"run summaries need a database backend store, not {type(store).__name__}"
        return jsonify({"error_code": "NOT_IMPLEMENTED", "message": message}), 501
    return jsonify({"runs": read_summaries(store, int(experiment_id), match, status, tags, metrics)})


def _with_summaries() -> Flask:
    from mlflow.server import app

    if SUMMARIES_PATH not in {rule.rule for rule in app.url_map.iter_rules()}:
        app.add_url_rule(SUMMARIES_PATH, view_func=summaries, methods=["POST"])
    return app


def create_app() -> Any:
    """MLflow's tracking server with the summaries read (the app "wam")."""
    from mlflow.server.fastapi_app import create_fastapi_app

    return create_fastapi_app(_with_summaries())


def create_auth_app() -> Any:
    """MLflow's basic-auth server with the summaries read, which needs read permission on the
    experiment (the app "wam-basic-auth")."""
    from mlflow.server import auth

    auth.BEFORE_REQUEST_VALIDATORS[(SUMMARIES_PATH, "POST")] = auth.validate_can_read_experiment
    return auth.create_app(_with_summaries())
