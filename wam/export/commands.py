"""`wam export CHECKPOINT OUT_DIR`."""

from __future__ import annotations

from pathlib import Path

import click

from wam.cli_support import clean_errors


@click.command("export")
@click.argument("checkpoint", type=click.Path(path_type=Path))
@click.argument("out_dir", type=click.Path(path_type=Path))
@click.option(
    "--format",
    "graph_format",
    type=click.Choice(["onnx", "pt2"]),
    default="onnx",
    show_default=True,
    help="onnx: runs with onnxruntime and numpy (wam.runtime); pt2: torch.export programs.",
)
@click.option(
    "--store",
    "store_path",
    type=click.Path(path_type=Path),
    default=None,
    help="Episode store whose observations the parity check uses; default: the one the checkpoint trained on.",
)
@click.option("--observations", "n_observations", type=click.IntRange(1), default=16, show_default=True)
@click.option("--force", is_flag=True, help="Replace a non-empty OUT_DIR.")
@clean_errors
def export_command(checkpoint, out_dir, graph_format, store_path, n_observations, force):
    """Export a checkpoint's policy to OUT_DIR: graphs, manifest.json, (diffusion) schedule.json.

    The export is written only if the exported chunks equal the PyTorch chunks within 1e-4 of
    the action scale on observations from a store (diffusion policies with the same noise).
    """
    from wam.export.write import export_checkpoint

    result = export_checkpoint(checkpoint, out_dir, graph_format, store_path, n_observations, force)
    m, p = result.manifest, result.parity
    click.echo(
        f"exported {m.policy} ({m.kind}, {', '.join(g.file for g in m.graphs.values())}) to {out_dir} "
        f"in {result.total_s:.1f} s (tracing {result.trace_s:.1f} s); parity on {p.observations} observations: "
        f"max error {p.max_error:.1e} of the action scale ({p.max_abs_error:.1e} physical), tolerance {p.tolerance:.0e}"
    )
