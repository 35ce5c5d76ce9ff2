"""`wam server`: a lab's MLflow tracking server, checked before it starts.

It runs `mlflow server` with
- run data in PostgreSQL (`--backend-store-uri postgresql://USER:PASSWORD@HOST:PORT/DB`, through
  psycopg2) or, on one machine, in sqlite;
- artifacts in S3 (`--artifacts-destination s3://BUCKET/PREFIX`) or a local folder, always
  proxied by the server (`--serve-artifacts`): clients upload and download through it and need
  no S3 credentials; the server takes its own from the environment (AWS_ACCESS_KEY_ID,
  AWS_SECRET_ACCESS_KEY, MLFLOW_S3_ENDPOINT_URL for an S3 that is not AWS's);
- optionally MLflow's basic-auth app (`--auth`): users, passwords and permissions, configured by
  the ini file named by MLFLOW_AUTH_CONFIG_PATH (its [mlflow] section: default_permission,
  database_uri, admin_username, admin_password) and MLFLOW_FLASK_SERVER_SECRET_KEY;
- the read of run summaries sweeps use (wam.tracking.server_app: MLflow's app, or its
  basic-auth app, with one more route), which is why it runs as `--app-name wam` or
  `wam-basic-auth`, never a bare `mlflow server`.

Everything MLflow would only find out later (a backend it cannot open, a missing driver, a bucket
that is not there, an incomplete auth file) is a one-sentence error naming the option, the
variable or the file, before the server starts (`check`). MLflow's job runner (GenAI jobs: LLM
judges, trace rollups; ~8 consumer processes that each import MLflow) is off unless
MLFLOW_SERVER_ENABLE_JOB_EXECUTION is set: sweeps do not use it.
"""

from __future__ import annotations

import configparser
import importlib.util
import os
import sys
import urllib.parse
from dataclasses import dataclass
from pathlib import Path

import click

from wam.cli_support import clean_errors
from wam.tracking.server_app import APP_NAMES

LAB_EXTRA = "pip install 'agile-wam-lab[lab]'"
POSTGRES_SCHEMES = ("postgresql", "postgresql+psycopg2")
PSYCOPG2 = "postgresql+psycopg2"  # what MLflow gets: SQLAlchemy's default PostgreSQL driver is psycopg 3
CONNECT_TIMEOUT_S = 5  # for the checks of the database and the bucket
SERVER_ENV_DEFAULTS = {"MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"}


class ServerError(ValueError):
    """A `wam server` setting that cannot work (exit 2); the message names the option, variable or file."""


@dataclass(frozen=True)
class LabServer:
    """What `mlflow server` is started with: the checked settings of `wam server`."""

    backend_store_uri: str  # a SQLAlchemy URI (postgresql+psycopg2://... or sqlite:///...)
    artifacts_destination: str  # s3://bucket/prefix or an absolute local folder
    host: str
    port: int
    workers: int
    allowed_hosts: str | None
    auth: bool

    def argv(self) -> list[str]:
        """The `mlflow server` command line (run with this Python)."""
        args = [
            sys.executable,
            "-m",
            "mlflow",
            "server",
            "--backend-store-uri",
            self.backend_store_uri,
            "--artifacts-destination",
            self.artifacts_destination,
            "--serve-artifacts",
            "--host",
            self.host,
            "--port",
            str(self.port),
            "--workers",
            str(self.workers),
        ]
        if self.allowed_hosts:
            args += ["--allowed-hosts", self.allowed_hosts]
        return [*args, "--app-name", APP_NAMES[self.auth]]

    def describe(self) -> str:
        """One line for the log: where the server listens and what it stores where (no passwords)."""
        return (
            f"MLflow tracking server on http://{self.host}:{self.port} ({self.workers} workers): runs in "
            f"{masked(self.backend_store_uri)}, artifacts in {self.artifacts_destination}, "
            f"basic-auth {'on' if self.auth else 'off'}"
        )


def masked(uri: str) -> str:
    """`uri` with its password replaced by ***."""
    parts = urllib.parse.urlsplit(uri)
    if parts.password is None:
        return uri
    netloc = parts.netloc.replace(f":{parts.password}@", ":***@", 1)
    return urllib.parse.urlunsplit(parts._replace(netloc=netloc))


def sqlalchemy_uri(uri: str, where: str) -> str:
    """The SQLAlchemy URI MLflow gets for the database `uri` (named `where` in errors):
    postgresql:// becomes postgresql+psycopg2:// (psycopg2 must be installed); sqlite:/// stays."""
    scheme = uri.split("://", 1)[0] if "://" in uri else ""
    if scheme == "sqlite" and uri.startswith("sqlite:///") and len(uri) > len("sqlite:///"):
        return uri
    if scheme not in POSTGRES_SCHEMES:
        raise ServerError(
            f"{where} {masked(uri)!r} is not a database MLflow can use here: expected "
            "postgresql://USER:PASSWORD@HOST:PORT/DB or sqlite:///PATH.db"
        )
    parts = urllib.parse.urlsplit(uri)
    if not parts.hostname or not parts.username or parts.path.strip("/") == "":
        raise ServerError(f"{where} {masked(uri)!r} lacks a part: expected postgresql://USER:PASSWORD@HOST:PORT/DB")
    if importlib.util.find_spec("psycopg2") is None:
        raise ServerError(f"{where} is PostgreSQL, whose driver psycopg2 is not installed: {LAB_EXTRA}")
    return PSYCOPG2 + uri[len(scheme) :]


def check_database(uri: str, where: str) -> None:
    """ServerError unless the PostgreSQL database of `uri` (a SQLAlchemy URI) accepts a connection
    within CONNECT_TIMEOUT_S, or the folder of a sqlite file is there."""
    if uri.startswith("sqlite:///"):
        folder = Path(uri[len("sqlite:///") :]).resolve().parent
        if not folder.is_dir():
            raise ServerError(f"{where} {uri!r}: the folder {folder} does not exist")
        return
    import psycopg2

    libpq = "postgresql" + uri[len(PSYCOPG2) :]
    try:
        psycopg2.connect(libpq, connect_timeout=CONNECT_TIMEOUT_S).close()
    except psycopg2.Error as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ServerError(f"{where} {masked(uri)!r}: PostgreSQL refused or did not answer ({reason})") from None


def checked_artifacts(destination: str) -> str:
    """The checked --artifacts-destination: an S3 bucket the server's credentials reach (the
    endpoint from MLFLOW_S3_ENDPOINT_URL, else AWS), or an absolute local folder."""
    if not destination.startswith("s3://"):
        if "://" in destination:
            raise ServerError(f"--artifacts-destination {destination!r}: expected s3://BUCKET/PREFIX or a local folder")
        return str(Path(destination).resolve())
    bucket = urllib.parse.urlsplit(destination).netloc
    if not bucket:
        raise ServerError(f"--artifacts-destination {destination!r} names no bucket: expected s3://BUCKET/PREFIX")
    if importlib.util.find_spec("boto3") is None:
        raise ServerError(f"--artifacts-destination is S3, whose client boto3 is not installed: {LAB_EXTRA}")
    import boto3
    import botocore.config
    import botocore.exceptions

    endpoint = os.environ.get("MLFLOW_S3_ENDPOINT_URL") or None
    where = endpoint or "AWS S3"
    session = boto3.Session()
    if session.get_credentials() is None:
        raise ServerError(
            f"--artifacts-destination {destination}: no S3 credentials for {where}; set AWS_ACCESS_KEY_ID "
            "and AWS_SECRET_ACCESS_KEY (and MLFLOW_S3_ENDPOINT_URL for an S3 that is not AWS's)"
        )
    timeouts = botocore.config.Config(
        connect_timeout=CONNECT_TIMEOUT_S, read_timeout=CONNECT_TIMEOUT_S, retries={"max_attempts": 1}
    )
    try:
        session.client("s3", endpoint_url=endpoint, config=timeouts).head_bucket(Bucket=bucket)
    except (botocore.exceptions.BotoCoreError, botocore.exceptions.ClientError) as exc:
        raise ServerError(
            f"--artifacts-destination {destination}: bucket {bucket!r} at {where} is not usable ({exc})"
        ) from None
    return destination


def check_auth() -> None:
    """ServerError unless MLflow's basic-auth app has what it needs: the ini file named by
    MLFLOW_AUTH_CONFIG_PATH with an [mlflow] section (a known default_permission, a usable
    database_uri, admin_username, admin_password or MLFLOW_AUTH_ADMIN_PASSWORD), and
    MLFLOW_FLASK_SERVER_SECRET_KEY (the CSRF key every worker shares)."""
    if importlib.util.find_spec("flask_wtf") is None:
        raise ServerError(f"--auth needs MLflow's auth extra (Flask-WTF), which is not installed: {LAB_EXTRA}")
    from mlflow.server.auth.config import read_auth_config
    from mlflow.server.auth.permissions import ALL_PERMISSIONS

    path = os.environ.get("MLFLOW_AUTH_CONFIG_PATH")
    if not path:
        raise ServerError(
            "--auth needs MLFLOW_AUTH_CONFIG_PATH, the path of an ini file whose [mlflow] section sets "
            "default_permission, database_uri, admin_username and admin_password (docs/sweeps.md)"
        )
    where = f"MLFLOW_AUTH_CONFIG_PATH={path}"
    parser = configparser.ConfigParser()
    try:
        found = parser.read(path)
    except configparser.Error as exc:
        raise ServerError(f"{where}: not an ini file ({exc.message})") from None
    if not found:
        raise ServerError(f"{where}: no such file")
    if not parser.has_section("mlflow"):
        raise ServerError(f"{where}: no [mlflow] section")
    for key in ("default_permission", "database_uri"):
        if not parser.get("mlflow", key, fallback=""):
            raise ServerError(f"{where}: [mlflow] {key} is missing")
    config = read_auth_config()  # MLflow's own reading: the MLFLOW_AUTH_ADMIN_* variables win over the file
    if config.default_permission not in ALL_PERMISSIONS:
        raise ServerError(
            f"{where}: [mlflow] default_permission {config.default_permission!r} is not one of "
            f"{', '.join(sorted(ALL_PERMISSIONS))}"
        )
    users_db = sqlalchemy_uri(config.database_uri, f"{where}: [mlflow] database_uri")
    if users_db != config.database_uri:
        raise ServerError(
            f"{where}: [mlflow] database_uri must name its driver, {masked(users_db)!r}: MLflow hands it to "
            "SQLAlchemy as it is, whose default PostgreSQL driver (psycopg 3) is not the one the lab extra installs"
        )
    check_database(users_db, f"{where}: [mlflow] database_uri")
    if not config.admin_username or not config.admin_password:
        raise ServerError(
            f"{where}: [mlflow] admin_username and admin_password (or MLFLOW_AUTH_ADMIN_PASSWORD) must be set: "
            "MLflow creates that admin user on its first start and ships no default password"
        )
    if not os.environ.get("MLFLOW_FLASK_SERVER_SECRET_KEY"):
        raise ServerError(
            "--auth needs MLFLOW_FLASK_SERVER_SECRET_KEY, a fixed random string (the CSRF key of the "
            "server's workers; keep it the same across restarts)"
        )


def check_installed() -> None:
    """ServerError unless MLflow finds this package's server apps (its "mlflow.app" entry points,
    written when the package is installed)."""
    from importlib.metadata import entry_points

    found = {point.name for point in entry_points(group="mlflow.app")}
    missing = sorted(set(APP_NAMES.values()) - found)
    if missing:
        raise ServerError(
            f"MLflow does not find the server app(s) {', '.join(missing)} of this package: it is not installed "
            "(or installed before they existed); run pip install -e . in the repository"
        )


def check(
    backend_store_uri: str,
    destination: str,
    host: str,
    port: int,
    workers: int,
    allowed_hosts: str | None,
    auth: bool,
) -> LabServer:
    """The settings of `wam server`, checked against the database, the bucket and the auth file."""
    check_installed()
    backend = sqlalchemy_uri(backend_store_uri, "--backend-store-uri")
    check_database(backend, "--backend-store-uri")
    artifacts = checked_artifacts(destination)
    if auth:
        check_auth()
    return LabServer(backend, artifacts, host, port, workers, allowed_hosts, auth)


@click.command("server")
@click.option(
    "--backend-store-uri",
    required=True,
    help="Where runs, params and metrics go: postgresql://USER:PASSWORD@HOST:PORT/DB (a lab), "
    "or sqlite:///PATH.db (one machine).",
)
@click.option(
    "--artifacts-destination",
    required=True,
    help="Where checkpoints and other artifacts go: s3://BUCKET/PREFIX (credentials and "
    "MLFLOW_S3_ENDPOINT_URL from the environment), or a local folder. Clients reach them through the server.",
)
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to listen on (0.0.0.0: every interface).")
@click.option("--port", default=5000, show_default=True, type=click.IntRange(1, 65535), help="TCP port.")
@click.option("--workers", default=4, show_default=True, type=click.IntRange(min=1), help="Server processes.")
@click.option(
    "--allowed-hosts",
    default=None,
    help="Comma-separated host names clients use in their --tracking-uri (e.g. head,head.lab.org); "
    "MLflow refuses others. Loopback and private IP addresses are always allowed.",
)
@click.option(
    "--auth",
    is_flag=True,
    help="MLflow's basic-auth app: users, passwords, permissions (ini file: $MLFLOW_AUTH_CONFIG_PATH).",
)
@clean_errors
def server_command(
    backend_store_uri: str,
    artifacts_destination: str,
    host: str,
    port: int,
    workers: int,
    allowed_hosts: str | None,
    auth: bool,
) -> None:
    """Start the lab's MLflow tracking server (checked first; it then runs in this process)."""
    server = check(backend_store_uri, artifacts_destination, host, port, workers, allowed_hosts, auth)
    click.echo(f"wam server: {server.describe()}", err=True)
    env = {**SERVER_ENV_DEFAULTS, **os.environ}
    sys.stdout.flush()
    sys.stderr.flush()  # execve drops what Python has not written yet
    os.execve(sys.executable, server.argv(), env)
