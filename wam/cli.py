"""`wam` command line: one entry point; each subcommand lives beside the code it drives.

Subcommands are imported only when invoked, so `wam --help` stays fast and `wam report`
never imports torch, Ray or the training code.
"""

from __future__ import annotations

import importlib

import click

# name -> "module:attribute" of a click command or group
SUBCOMMANDS = {
    "demos": "wam.demos_cli:demos",
    "data": "wam.datasets.commands:data",
    "train": "wam.train_cli:train_command",
    "eval": "wam.evaluate.commands:eval_command",
    "sweep": "wam.sweep.commands:sweep",
    "report": "wam.report.commands:report",
    "latency": "wam.latency:latency_command",
    "export": "wam.export.commands:export_command",
    "run": "wam.deploy.commands:run_command",
    "trials": "wam.trials_cli:trials",
    "server": "wam.tracking.server:server_command",
}

HELP = {
    "demos": "Scripted-expert demonstrations into an episode store.",
    "data": "Robot datasets (LeRobot v3.0, zarr replay buffers) in and out of an episode store.",
    "train": "One training trial from a config file plus dotted overrides.",
    "eval": "Closed-loop success rate of a checkpoint on a task.",
    "sweep": "Plan, run and inspect a YAML sweep (Ray + MLflow).",
    "report": "Tables and figures for a sweep, from MLflow.",
    "latency": "Batch-1 inference-latency benchmark over policies.",
    "export": "A checkpoint as ONNX (or pt2) graphs + manifest, checked against PyTorch.",
    "run": "A checkpoint or export in a fixed-rate control loop on a task (timing stats).",
    "trials": "Record a trial's success on a real robot (Table II of the report).",
    "server": "The lab's MLflow tracking server: PostgreSQL, artifacts in S3, optional basic-auth.",
}


class LazyGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(SUBCOMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in SUBCOMMANDS:
            return None
        module_name, attr = SUBCOMMANDS[name].split(":")
        return getattr(importlib.import_module(module_name), attr)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        with formatter.section("Commands"):
            formatter.write_dl([(name, HELP[name]) for name in SUBCOMMANDS])


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="agile-wam-lab")
def main() -> None:
    """Agile-WAM lab: demos -> train -> eval -> sweeps on Ray -> MLflow -> reports."""


if __name__ == "__main__":
    main()
