"""Opening an MLflow tracking store safely: one place for what every reader and writer needs.

- Embedded sqlite stores (`sqlite:///path/mlflow.db`): the first process to open a store
  creates it while it holds an exclusive file lock on `<db>.lock`; processes that start at
  the same moment wait for it instead of racing in the migration (MLflow's own behaviour:
  "database is locked", a half-migrated store). A new store is a copy of an empty one that
  MLflow created and migrated once per MLflow version, kept in the shared cache
  (wam.data.cache): MLflow's schema migrations cost ~2 s of CPU for every new store, the copy
  milliseconds. The copy's Default experiment gets the artifact folder MLflow would have given
  it (`./mlruns/0` of the creating process).
- Remote stores (`http(s)://`): bounded retries and timeouts (MLFLOW_HTTP_REQUEST_* unless
  the user set them), and a reachability probe, so an unreachable server is a one-line
  TrackingError naming the URI within seconds instead of minutes of silent retries. Then one
  authenticated call (the probe's /health is open even under basic-auth): a server that refuses
  the credentials of MLFLOW_TRACKING_USERNAME / MLFLOW_TRACKING_PASSWORD fails there, before
  anything starts. Every request a server refuses (HTTP 401: who the user is, 403: what the user
  may do, such as writing into another user's experiment) is a TrackingError naming the server,
  the user and the refused call (`ServerClient`).
- Reading must not create a store: `exists()` says whether a sqlite file is there.
- Which store: `resolve_uri()` (--tracking-uri, else $MLFLOW_TRACKING_URI, else ./mlflow.db).
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import os
import sqlite3
import tempfile
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mlflow
from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient

from wam import schema
from wam.data.cache import demo_cache_dir
from wam.locks import exclusive

if TYPE_CHECKING:
    from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore

DEFAULT_TRACKING_URI = "sqlite:///mlflow.db"
HTTP_ENV = {
    "MLFLOW_HTTP_REQUEST_MAX_RETRIES": "2",
    "MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR": "1",
    "MLFLOW_HTTP_REQUEST_TIMEOUT": "10",
}
PROBE_TIMEOUT_S = 5.0
SQLITE = "sqlite:///"


class TrackingError(ValueError):
    """The tracking store cannot be used (bad input to the command: exit 2); the message names the URI."""


def resolve_uri(tracking_uri: str | None) -> str:
    """The store a command uses: tracking_uri, else $MLFLOW_TRACKING_URI, else
    sqlite:///mlflow.db in the current folder."""
    return tracking_uri or os.environ.get("MLFLOW_TRACKING_URI") or DEFAULT_TRACKING_URI


def sqlite_path(uri: str) -> Path | None:
    """The database file of an embedded sqlite store, else None."""
    return Path(uri[len(SQLITE) :]) if uri.startswith(SQLITE) else None


def store_dir(uri: str) -> Path:
    """Folder of a sqlite tracking store (optuna.db, wam_sweeps/, mlartifacts/ go there); else the cwd."""
    path = sqlite_path(uri)
    return path.resolve().parent if path is not None else Path.cwd()


def exists(uri: str) -> bool:
    """False only for a sqlite store whose file is not there yet (nothing was ever tracked)."""
    path = sqlite_path(uri)
    return path is None or path.exists()


def is_server(uri: str) -> bool:
    """Whether `uri` names a tracking server (http/https) rather than a store this process opens."""
    return uri.startswith(("http://", "https://"))


def probe(uri: str) -> None:
    """TrackingError unless the tracking server at `uri` answers within PROBE_TIMEOUT_S."""
    try:
        with urllib.request.urlopen(uri.rstrip("/") + "/health", timeout=PROBE_TIMEOUT_S) as reply:
            if reply.status >= 500:
                raise TrackingError(f"tracking server {uri} answered HTTP {reply.status} to /health")
    except (urllib.error.URLError, OSError, ValueError) as exc:
        reason = getattr(exc, "reason", exc)
        raise TrackingError(
            f"tracking server {uri} is not reachable ({reason}); start it, or pass another --tracking-uri"
        ) from None


def refusal(uri: str, call: str, exc: MlflowException) -> TrackingError | None:
    """The TrackingError for a request the server at `uri` refused (HTTP 401 or 403), else None."""
    status = exc.get_http_status_code()
    user = os.environ.get("MLFLOW_TRACKING_USERNAME")
    if status == 401 and not user:
        return TrackingError(
            f"tracking server {uri} asks for credentials and none were given: set MLFLOW_TRACKING_USERNAME "
            "and MLFLOW_TRACKING_PASSWORD to your account on it"
        )
    if status == 401:
        return TrackingError(
            f"tracking server {uri} refused the credentials of user {user!r} (HTTP 401): check "
            "MLFLOW_TRACKING_USERNAME and MLFLOW_TRACKING_PASSWORD"
        )
    if status == 403:
        who = f"user {user!r}" if user else "an anonymous client"
        return TrackingError(
            f"tracking server {uri} refused {call} to {who} (HTTP 403: no permission on that experiment, "
            "which another user owns): use an experiment of your own, or ask its owner or an admin of the "
            "server for EDIT permission on it"
        )
    return None


class ServerClient(MlflowClient):
    """An MlflowClient on a tracking server whose refusals (HTTP 401/403) raise TrackingError
    (`refusal`): every public method of MlflowClient is wrapped below."""

    def __init__(self, uri: str):
        super().__init__(tracking_uri=uri)
        self.uri = uri


def _naming_refusals(method: Callable[..., Any]) -> Callable[..., Any]:
    @functools.wraps(method)
    def call(self: ServerClient, *args: Any, **kwargs: Any) -> Any:
        try:
            return method(self, *args, **kwargs)
        except MlflowException as exc:
            error = refusal(self.uri, method.__name__, exc)
            if error is None:
                raise
            raise error from None

    return call


for _name, _method in inspect.getmembers(MlflowClient, inspect.isfunction):
    if not _name.startswith("_"):
        setattr(ServerClient, _name, _naming_refusals(_method))


def connect(uri: str) -> MlflowClient:
    """An MlflowClient on `uri`; a sqlite store is created/migrated once, under a file lock; a
    tracking server must answer and accept the user's credentials (TrackingError)."""
    path = sqlite_path(uri)
    if path is None:
        if not is_server(uri):
            return MlflowClient(tracking_uri=uri)
        for key, value in HTTP_ENV.items():
            os.environ.setdefault(key, value)
        probe(uri)
        client = ServerClient(uri)
        client.search_experiments(max_results=1)  # authenticated, unlike /health
        return client
    with exclusive(path.with_name(path.name + ".lock")):
        if not path.exists():
            _copy_empty_store(path)
        client = MlflowClient(tracking_uri=uri)
        client.search_experiments(max_results=1)  # migrates a store of an older MLflow
    return client


def database_store(client: Any) -> SqlAlchemyStore | None:
    """The database store behind `client`, an MlflowClient of an embedded store (MLflow keeps it
    in the client's tracking service, which has no public accessor); None for any other client.
    MLflow's SQLAlchemy store is imported here, not with this module: a tracking server's
    clients never need it, and it costs ~1.7 s of CPU to import."""
    from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore

    store = getattr(getattr(client, "_tracking_client", None), "store", None)
    return store if isinstance(store, SqlAlchemyStore) else None


def empty_store_template() -> Path:
    """An empty store MLflow created and migrated, one per MLflow version, in the shared cache."""
    template = demo_cache_dir() / f"mlflow-empty-{mlflow.__version__}.db"
    with exclusive(template.with_name(template.name + ".lock")):
        if not template.exists():
            with _sibling_temp(template) as fresh:
                MlflowClient(tracking_uri=SQLITE + str(fresh)).search_experiments(max_results=1)
                os.replace(fresh, template)
    return template


def _copy_empty_store(path: Path) -> None:
    """A new store at `path`: the template's bytes, its Default experiment re-homed here."""
    now_ms = schema.now_ms()
    with _sibling_temp(path) as fresh:
        fresh.write_bytes(empty_store_template().read_bytes())
        with contextlib.closing(sqlite3.connect(fresh)) as db, db:
            db.execute(
                "UPDATE experiments SET artifact_location = ?, creation_time = ?, last_update_time = ? "
                "WHERE experiment_id = 0",
                (str(Path.cwd().resolve() / "mlruns" / "0"), now_ms, now_ms),
            )
        os.replace(fresh, path)


@contextlib.contextmanager
def _sibling_temp(path: Path) -> Iterator[Path]:
    """A unique file name beside `path` (same filesystem, so os.replace is atomic); removed
    if it is still there afterwards."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(handle)
    os.unlink(name)  # MLflow must find no file there: an empty one is not a store
    try:
        yield Path(name)
    finally:
        Path(name).unlink(missing_ok=True)
