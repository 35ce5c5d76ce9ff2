"""Real servers of a lab's tracking stack, on 127.0.0.1 only, for the tests and the cluster harness:
PostgreSQL (`Postgres`), moto's S3 (`MotoS3`) and an `mlflow server` started through `wam server`
(`MlflowServer`: start, stop, kill, restart on the same port and backend). Each is a process of
its own; `stop()` ends it and everything it started.

PostgreSQL runs from /usr/lib/postgresql/<version>/bin (the Debian package `postgresql`, which
.ci/setup-postgres installs where it is missing); `initdb` refuses to run as root, so as root the
cluster belongs to the `postgres` user (runuser) and lives in a folder of its own under /tmp
(pytest's folders are private to root; a unix socket path must stay under 108 bytes). TCP logins
need a password.
"""

from __future__ import annotations

import base64
import configparser
import contextlib
import json
import os
import pwd
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path

BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parents[1]
FAST_UNSAFE = ("-c", "fsync=off", "-c", "synchronous_commit=off", "-c", "full_page_writes=off")  # test data only
MOTO_CREDENTIALS = {
    "AWS_ACCESS_KEY_ID": "lab-test",
    "AWS_SECRET_ACCESS_KEY": "lab-test",
    "AWS_DEFAULT_REGION": "us-east-1",
}
LAB_ADMIN = {"admin": "admin", "password": "lab-admin-password", "default_permission": "READ"}
CLIENT_SECRETS = ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_SESSION_TOKEN", "MLFLOW_S3_ENDPOINT_URL")


def free_port() -> int:
    """A TCP port of 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def postgres_bin() -> Path | None:
    """The bin folder of the newest PostgreSQL under /usr/lib/postgresql, else None."""
    found = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"), key=lambda p: int(p.parts[-3]))
    return found[-1].parent if found else None


def wait_until(ready, what: str, timeout_s: float, process: subprocess.Popen | None, log: Path | None) -> None:
    """Poll `ready()` every 0.3 s until it is true; RuntimeError (with the log's tail) if `process`
    exits first or `timeout_s` passes."""
    deadline = time.monotonic() + timeout_s
    while not ready():
        exited = process is not None and process.poll() is not None
        if exited or time.monotonic() > deadline:
            tail = log.read_text(errors="replace")[-4000:] if log is not None and log.exists() else ""
            state = f"exited with {process.returncode}" if exited and process else f"not ready after {timeout_s:g} s"
            raise RuntimeError(f"{what} {state}; its log ({log}):\n{tail}")
        time.sleep(0.3)


def stop_group(process: subprocess.Popen, timeout_s: float = 30) -> None:
    """SIGTERM to the process group `process` leads (start_new_session=True), SIGKILL after timeout_s."""
    if process.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            pass
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)  # what the leader left behind
    process.wait(timeout=timeout_s)


class Postgres:
    """A throw-away PostgreSQL cluster on 127.0.0.1:`port` with a superuser `postgres`."""

    def __init__(self, port: int | None = None):
        bin_dir = postgres_bin()
        if bin_dir is None:
            raise FileNotFoundError("no /usr/lib/postgresql/*/bin/initdb: install the Debian package postgresql")
        self.bin = bin_dir
        self.port = port or free_port()
        self.password = secrets.token_hex(12)
        self.root = Path(tempfile.mkdtemp(prefix="wampg", dir="/tmp"))
        self.as_postgres = os.geteuid() == 0  # initdb refuses root
        self.log = self.root / "postgres.log"
        self.started = False

    def _run(self, *args: str) -> None:
        """A PostgreSQL program, as the user `postgres` when this process is root; RuntimeError
        with what it printed if it fails."""
        prefix = ["runuser", "-u", "postgres", "--"] if self.as_postgres else []
        done = subprocess.run([*prefix, *args], capture_output=True, text=True, timeout=120)
        if done.returncode != 0:
            raise RuntimeError(f"{Path(args[0]).name} exited with {done.returncode}: {done.stdout}{done.stderr}")

    def start(self) -> Postgres:
        data, sockets, pwfile = self.root / "data", self.root / "sock", self.root / "pw"
        sockets.mkdir()
        pwfile.write_text(self.password)
        if self.as_postgres:
            user = pwd.getpwnam("postgres")
            for path in (self.root, sockets, pwfile):
                os.chown(path, user.pw_uid, user.pw_gid)
        self._run(
            str(self.bin / "initdb"),
            f"--pgdata={data}",
            "--username=postgres",
            f"--pwfile={pwfile}",
            "--auth-host=scram-sha-256",
            "--auth-local=peer" if self.as_postgres else "--auth-local=trust",
            "--encoding=UTF8",
            "--no-sync",
        )
        options = " ".join(["-c listen_addresses=127.0.0.1", f"-p {self.port}", f"-k {sockets}", *FAST_UNSAFE])
        self._run(
            str(self.bin / "pg_ctl"), f"--pgdata={data}", f"--log={self.log}", "-w", "-t", "60", "-o", options, "start"
        )
        self.started = True
        return self

    def admin(self, *statements: str) -> None:
        """Run SQL statements as the superuser, each in its own transaction (CREATE DATABASE needs that)."""
        import psycopg2

        db = psycopg2.connect(
            host="127.0.0.1", port=self.port, user="postgres", password=self.password, dbname="postgres"
        )
        try:
            db.autocommit = True
            with db.cursor() as cursor:
                for statement in statements:
                    cursor.execute(statement)
        finally:
            db.close()

    def database(self, name: str, user: str = "mlflow", password: str = "mlflow-pw") -> str:
        """A new database `name` owned by the login `user` (created if needed); its postgresql:// URI."""
        import psycopg2

        try:
            self.admin(f"CREATE ROLE {user} LOGIN PASSWORD '{password}'")
        except psycopg2.errors.DuplicateObject:
            pass
        self.admin(f"CREATE DATABASE {name} OWNER {user}")
        return f"postgresql://{user}:{password}@127.0.0.1:{self.port}/{name}"

    def stop(self) -> None:
        """pg_ctl stop -m fast, then the folder is removed."""
        try:
            if self.started:
                self._run(str(self.bin / "pg_ctl"), f"--pgdata={self.root / 'data'}", "-m", "fast", "-w", "stop")
                self.started = False
        finally:
            shutil.rmtree(self.root, ignore_errors=True)


class MotoS3:
    """moto's S3 server on 127.0.0.1:`port` (in memory: its objects end with it)."""

    def __init__(self, log: Path, port: int | None = None):
        self.port = port or free_port()
        self.log = log
        self.endpoint = f"http://127.0.0.1:{self.port}"
        self.process: subprocess.Popen | None = None

    @property
    def env(self) -> dict[str, str]:
        """What a process needs to reach this S3 (the server's side; clients never need it)."""
        return {**MOTO_CREDENTIALS, "MLFLOW_S3_ENDPOINT_URL": self.endpoint}

    def start(self) -> MotoS3:
        with open(self.log, "w") as log:
            self.process = subprocess.Popen(
                [str(BIN / "moto_server"), "-H", "127.0.0.1", "-p", str(self.port)],
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        wait_until(lambda: _answers(self.endpoint), "moto_server", 60, self.process, self.log)
        return self

    def client(self):
        """A boto3 S3 client of this server."""
        import boto3

        return boto3.client(
            "s3",
            endpoint_url=self.endpoint,
            aws_access_key_id=MOTO_CREDENTIALS["AWS_ACCESS_KEY_ID"],
            aws_secret_access_key=MOTO_CREDENTIALS["AWS_SECRET_ACCESS_KEY"],
            region_name=MOTO_CREDENTIALS["AWS_DEFAULT_REGION"],
        )

    def bucket(self, name: str) -> str:
        """A new bucket `name`; its s3:// URI."""
        self.client().create_bucket(Bucket=name)
        return f"s3://{name}"

    def objects(self, bucket: str, prefix: str = "") -> dict[str, bytes]:
        """Every object of `bucket` under `prefix`: key -> bytes."""
        client = self.client()
        out = {}
        for page in client.get_paginator("list_objects_v2").paginate(Bucket=bucket, Prefix=prefix):
            for entry in page.get("Contents", []):
                out[entry["Key"]] = client.get_object(Bucket=bucket, Key=entry["Key"])["Body"].read()
        return out

    def stop(self) -> None:
        if self.process is not None:
            stop_group(self.process)
            self.process = None


def _answers(url: str) -> bool:
    try:
        with urllib.request.urlopen(url, timeout=2):
            return True
    except urllib.error.HTTPError:
        return True  # it answered, with an error
    except OSError:
        return False


def _healthy(url: str) -> bool:
    try:
        with urllib.request.urlopen(url + "/health", timeout=2) as reply:
            return reply.status == 200
    except OSError:
        return False


def write_auth_config(
    path: Path, database_uri: str, admin: str, admin_password: str, default_permission: str = "READ"
) -> Path:
    """The ini file of MLflow's basic-auth app (MLFLOW_AUTH_CONFIG_PATH): users in `database_uri`."""
    config = configparser.ConfigParser()
    config["mlflow"] = {
        "default_permission": default_permission,
        "database_uri": database_uri.replace("postgresql://", "postgresql+psycopg2://", 1),
        "admin_username": admin,
        "admin_password": admin_password,
    }
    with open(path, "w") as f:
        config.write(f)
    return path


class MlflowServer:
    """`wam server` in a process group of its own, on a fixed port and backend, so an outage can
    be staged: `kill()` (SIGKILL, as a crash) or `stop()`, then `start()` again (or `restart()`)
    serves the same runs and artifacts at the same `uri`."""

    def __init__(
        self,
        workdir: Path,
        backend_store_uri: str,
        artifacts_destination: str,
        env: dict[str, str],
        auth_config: Path | None = None,
        port: int | None = None,
        workers: int = 1,
    ):
        """`auth_config`: the basic-auth ini file (write_auth_config); None serves without auth.
        `workers`: server processes (a test needs one; `wam server` defaults to 4)."""
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.port = port or free_port()
        self.uri = f"http://127.0.0.1:{self.port}"
        self.log = self.workdir / f"mlflow_server_{self.port}.log"
        self.args = [
            "--backend-store-uri",
            backend_store_uri,
            "--artifacts-destination",
            artifacts_destination,
            "--port",
            str(self.port),
            "--workers",
            str(workers),
            *(["--auth"] if auth_config is not None else []),
        ]
        self.env = {**os.environ, **env, "PYTHONPATH": str(REPO)}
        if auth_config is not None:
            self.env["MLFLOW_AUTH_CONFIG_PATH"] = str(auth_config)
            self.env.setdefault("MLFLOW_FLASK_SERVER_SECRET_KEY", secrets.token_hex(16))
        for key in ("MLFLOW_TRACKING_URI", "MLFLOW_TRACKING_USERNAME", "MLFLOW_TRACKING_PASSWORD"):
            self.env.pop(key, None)
        self.process: subprocess.Popen | None = None

    def start(self, timeout_s: float = 180) -> MlflowServer:
        """`wam server ...` until /health answers (a new PostgreSQL database is migrated first)."""
        with open(self.log, "a") as log:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "wam.cli", "server", *self.args],
                stdout=log,
                stderr=subprocess.STDOUT,
                env=self.env,
                cwd=self.workdir,
                start_new_session=True,
            )
        wait_until(lambda: _healthy(self.uri), f"wam server on {self.uri}", timeout_s, self.process, self.log)
        return self

    def stop(self) -> None:
        """SIGTERM to the server and its workers (SIGKILL after 30 s)."""
        if self.process is not None:
            stop_group(self.process)
            self.process = None

    def kill(self) -> None:
        """SIGKILL to the server and its workers at once: a crash."""
        if self.process is not None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(timeout=30)
            self.process = None

    def restart(self, timeout_s: float = 180) -> MlflowServer:
        self.stop()
        return self.start(timeout_s)

    def create_user(self, username: str, password: str) -> None:
        """A basic-auth user, created by the admin of the server's auth file (MLflow's auth REST API)."""
        admin = configparser.ConfigParser()
        admin.read(self.env["MLFLOW_AUTH_CONFIG_PATH"])
        login = f"{admin['mlflow']['admin_username']}:{admin['mlflow']['admin_password']}"
        request = urllib.request.Request(
            self.uri + "/api/2.0/mlflow/users/create",
            data=json.dumps({"username": username, "password": password}).encode(),
            headers={
                "Content-Type": "application/json",
                "Authorization": "Basic " + base64.b64encode(login.encode()).decode(),
            },
            method="POST",
        )
        urllib.request.urlopen(request, timeout=30).close()  # HTTPError unless the server created the user


def client_env(uri: str, user: str | None = None, password: str | None = None) -> dict[str, str]:
    """The environment of a client process (`wam sweep ...`) of the server at `uri`: no S3
    credentials (the server proxies artifacts), optionally a basic-auth account."""
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in CLIENT_SECRETS and not k.startswith(("MLFLOW_TRACKING_", "RAY_"))  # a local Ray of its own
    }
    env.update({"MLFLOW_TRACKING_URI": uri, "PYTHONPATH": str(REPO), "WAM_NO_PROGRESS": "1"})
    if user is not None and password is not None:
        env.update({"MLFLOW_TRACKING_USERNAME": user, "MLFLOW_TRACKING_PASSWORD": password})
    return env


class LabStack:
    """PostgreSQL + moto S3 (one bucket), and `wam server`s on them (`server`): what a lab runs,
    on loopback."""

    def __init__(self, workdir: Path, bucket: str = "lab"):
        self.workdir = Path(workdir)
        self.postgres = Postgres()
        self.s3 = MotoS3(self.workdir / "moto.log")
        self.bucket = bucket

    def start(self) -> LabStack:
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.postgres.start()
        self.s3.start()
        self.s3.bucket(self.bucket)
        return self

    def server(
        self, database: str, auth: dict[str, str] | None = None, port: int | None = None, workers: int = 1
    ) -> MlflowServer:
        """A server (not started) on a new database `database`, artifacts under s3://bucket/<database>;
        `auth`: {"admin", "password", "default_permission"} turns basic-auth on, its users in
        the database <database>_users."""
        backend = self.postgres.database(database)
        auth_config = None
        if auth is not None:
            auth_config = write_auth_config(
                self.workdir / f"{database}_auth.ini",
                self.postgres.database(f"{database}_users"),
                auth["admin"],
                auth["password"],
                auth.get("default_permission", "READ"),
            )
        return MlflowServer(
            self.workdir / database,
            backend,
            f"s3://{self.bucket}/{database}",
            self.s3.env,
            auth_config,
            port,
            workers,
        )

    def stop(self) -> None:
        self.s3.stop()
        self.postgres.stop()


@contextlib.contextmanager
def lab_stack(workdir: Path) -> Iterator[LabStack]:
    """A started LabStack, stopped at the end whatever happens."""
    stack = LabStack(workdir)
    try:
        yield stack.start()
    finally:
        stack.stop()
