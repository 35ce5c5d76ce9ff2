"""`wam server`: settings that cannot work are one sentence naming the option, variable or file
(exit 2) before MLflow starts, checked against a real PostgreSQL and moto S3 on 127.0.0.1; the
started server says where it keeps what, without the database password."""

from __future__ import annotations

import sys

import pytest
from click.testing import CliRunner

from wam.cli import main


def server(*args: str) -> tuple[int, str]:
    """`wam server ARGS` in this process: exit code and output (it fails before starting MLflow)."""
    result = CliRunner().invoke(main, ["server", *args])
    assert "Traceback" not in result.output
    return result.exit_code, result.output


@pytest.fixture
def sqlite_uri(tmp_path) -> str:
    return f"sqlite:///{tmp_path / 'mlflow.db'}"


@pytest.mark.parametrize(
    "uri",
    ["mysql://mlflow:secret-pw@127.0.0.1/db", "postgresql+psycopg://mlflow:secret-pw@127.0.0.1/db", "mlflow.db"],
)
def test_a_backend_that_is_not_postgresql_or_sqlite_names_the_option(uri, tmp_path):
    code, output = server("--backend-store-uri", uri, "--artifacts-destination", str(tmp_path))
    assert code == 2 and "--backend-store-uri" in output, output
    assert "expected postgresql://USER:PASSWORD@HOST:PORT/DB or sqlite:///PATH.db" in output
    assert "secret-pw" not in output


def test_postgresql_without_psycopg2_says_which_extra_to_install(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "psycopg2", None)  # what an environment without it finds
    code, output = server("--backend-store-uri", "postgresql://u:p@127.0.0.1:5432/db", "--artifacts-destination", "x")
    assert code == 2 and "--backend-store-uri is PostgreSQL, whose driver psycopg2 is not installed" in output
    assert "pip install 'agile-wam-lab[lab]'" in output


def test_a_package_installed_without_its_server_apps_says_to_reinstall(monkeypatch, sqlite_uri, tmp_path):
    """`wam server` runs MLflow as this package's app: an install that predates its entry points
    (or none at all) is told to reinstall, before MLflow fails to find the app."""
    import importlib.metadata

    monkeypatch.setattr(importlib.metadata, "entry_points", lambda group: [])
    code, output = server("--backend-store-uri", sqlite_uri, "--artifacts-destination", str(tmp_path))
    assert code == 2 and "does not find the server app(s) wam, wam-basic-auth" in output, output
    assert "pip install -e ." in output


def test_a_database_that_refuses_the_login_is_named_without_its_password(lab, tmp_path):
    uri = f"postgresql://mlflow:wrong-secret@127.0.0.1:{lab.postgres.port}/postgres"
    code, output = server("--backend-store-uri", uri, "--artifacts-destination", str(tmp_path))
    assert code == 2, output
    assert f"--backend-store-uri 'postgresql+psycopg2://mlflow:***@127.0.0.1:{lab.postgres.port}/postgres'" in output
    assert "PostgreSQL refused or did not answer" in output and "wrong-secret" not in output


def test_an_s3_destination_needs_credentials_and_a_bucket_that_exists(lab, sqlite_uri, monkeypatch, tmp_path):
    for key, value in lab.s3.env.items():
        monkeypatch.setenv(key, value)
    code, output = server("--backend-store-uri", sqlite_uri, "--artifacts-destination", "s3://no-such-bucket/x")
    assert code == 2 and f"bucket 'no-such-bucket' at {lab.s3.endpoint} is not usable" in output, output

    for key in ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_PROFILE"):
        monkeypatch.delenv(key, raising=False)
    monkeypatch.setenv("AWS_SHARED_CREDENTIALS_FILE", str(tmp_path / "none"))
    monkeypatch.setenv("AWS_CONFIG_FILE", str(tmp_path / "none"))
    monkeypatch.setenv("AWS_EC2_METADATA_DISABLED", "true")  # no instance role to ask for
    code, output = server("--backend-store-uri", sqlite_uri, "--artifacts-destination", "s3://lab/x")
    assert code == 2 and f"no S3 credentials for {lab.s3.endpoint}; set AWS_ACCESS_KEY_ID" in output, output

    code, output = server("--backend-store-uri", sqlite_uri, "--artifacts-destination", "gs://lab/x")
    assert code == 2 and "--artifacts-destination 'gs://lab/x': expected s3://BUCKET/PREFIX" in output


def auth_ini(permission: str = "READ", users: str = "sqlite:///{tmp}/users.db", password: str = "a-long-password"):
    """An auth ini file's text ({tmp}: the test's folder)."""
    text = f"[mlflow]\ndefault_permission = {permission}\ndatabase_uri = {users}\nadmin_username = admin\n"
    return text + (f"admin_password = {password}\n" if password else "")


@pytest.mark.parametrize(
    "ini, secret_key, expected",
    [
        (None, "k", "--auth needs MLFLOW_AUTH_CONFIG_PATH"),
        ("", "k", "auth.ini: no such file"),
        ("[other]\nx = 1\n", "k", "auth.ini: no [mlflow] section"),
        ("[mlflow]\ndatabase_uri = sqlite:///u.db\n", "k", "auth.ini: [mlflow] default_permission is missing"),
        (auth_ini(users="postgresql://u:p@127.0.0.1:1/users"), "k", "[mlflow] database_uri must name its driver"),
        (auth_ini(permission="WRITE"), "k", "default_permission 'WRITE' is not one of"),
        (auth_ini(password=""), "k", "admin_username and admin_password (or MLFLOW_AUTH_ADMIN_PASSWORD) must be set"),
        (auth_ini(), "", "--auth needs MLFLOW_FLASK_SERVER_SECRET_KEY"),
    ],
    ids=[
        "no-variable",
        "no-file",
        "no-section",
        "no-permission",
        "driverless-uri",
        "bad-permission",
        "no-admin",
        "no-key",
    ],
)
def test_auth_needs_a_complete_ini_file_and_a_secret_key(ini, secret_key, expected, sqlite_uri, monkeypatch, tmp_path):
    for key in ("MLFLOW_AUTH_ADMIN_PASSWORD", "MLFLOW_AUTH_ADMIN_USERNAME", "MLFLOW_AUTH_CONFIG_PATH"):
        monkeypatch.delenv(key, raising=False)
    monkeypatch.setenv("MLFLOW_FLASK_SERVER_SECRET_KEY", secret_key)
    if ini is not None:
        path = tmp_path / "auth.ini"
        monkeypatch.setenv("MLFLOW_AUTH_CONFIG_PATH", str(path))
        if ini:
            path.write_text(ini.replace("{tmp}", str(tmp_path)))
    code, output = server("--backend-store-uri", sqlite_uri, "--artifacts-destination", str(tmp_path), "--auth")
    assert code == 2 and expected in output, output


def test_the_lab_server_says_where_it_keeps_what_without_the_password(lab, lab_server):
    assert lab_server.log.read_text().splitlines()[0] == (
        f"wam server: MLflow tracking server on {lab_server.uri} (1 workers): runs in "
        f"postgresql+psycopg2://mlflow:***@127.0.0.1:{lab.postgres.port}/runs, artifacts in s3://lab/runs, "
        "basic-auth off"
    )
