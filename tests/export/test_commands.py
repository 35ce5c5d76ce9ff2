"""`wam export` on the command line: what it prints, and one clear error (exit 2) for input
that does not fit, before any tracing."""

from __future__ import annotations

import json

from click.testing import CliRunner

from tests.export.conftest import tiny_checkpoint
from tests.policies.conftest import TINY
from wam.cli import main
from wam.configure import load_config
from wam.data.synthetic import ensure_synthetic_store


def test_the_command_writes_the_export_and_says_how_close_it_is(export_root):
    checkpoint, store = tiny_checkpoint(export_root / "cli", "vita")
    out = export_root / "cli" / "vita"
    result = CliRunner().invoke(
        main, ["export", str(checkpoint), str(out), "--store", str(store.path), "--observations", "4"]
    )
    assert result.exit_code == 0, result.output
    assert "exported vita (chunk, policy.onnx)" in result.output and "parity on 4 observations" in result.output
    assert json.loads((out / "manifest.json").read_text())["parity"]["observations"] == 4
    again = CliRunner().invoke(main, ["export", str(checkpoint), str(out), "--store", str(store.path)])
    assert again.exit_code == 2 and "exists and is not empty; pass --force" in again.output


def test_a_store_whose_observations_do_not_fit_the_checkpoint_is_named_with_both_shapes(export_root):
    checkpoint, _ = tiny_checkpoint(export_root / "misfit", "vita")
    other = load_config("cpu_small", ("policy.name=vita", *TINY, "obs.image_size=48", "task.name=synthetic"))
    store = ensure_synthetic_store(other, export_root / "misfit" / "data48")
    out = export_root / "misfit" / "out"
    result = CliRunner().invoke(main, ["export", str(checkpoint), str(out), "--store", str(store.path)])
    assert result.exit_code == 2
    assert f"episode store {store.path} does not fit the config" in result.output
    assert "attrs.image_size is 48, config expects 32" in result.output
    assert not out.exists()


def test_a_file_that_is_not_a_checkpoint_is_refused(tmp_path):
    bad = tmp_path / "best.pt"
    bad.write_text("hello")
    result = CliRunner().invoke(main, ["export", str(bad), str(tmp_path / "out")])
    assert result.exit_code == 2 and "not a torch checkpoint" in result.output
