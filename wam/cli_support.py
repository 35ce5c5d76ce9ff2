"""Shared pieces of the `wam` subcommands: the error policy and the config options.

Bad input (an unknown task or key, a store or checkpoint that does not fit, an unwritable
output path) prints one paragraph to stderr and exits with code 2, never a traceback; a
RuntimeError (an expert that keeps failing, a NaN loss) exits with code 1.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable, Sequence
from typing import Any

import click

from wam.config import Config, load_config

EXIT_BAD_INPUT = 2


def clean_errors(command: Callable[..., Any]) -> Callable[..., Any]:
    """ValueError (ConfigError, StoreError, shape mismatches) and OSError (a path that cannot
    be written) -> stderr paragraph, exit 2; RuntimeError -> stderr, exit 1. No traceback."""

    @functools.wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        name = click.get_current_context().command_path
        try:
            return command(*args, **kwargs)
        except ValueError as exc:
            click.echo(f"{name}: error: {exc}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        except OSError as exc:
            where = f"{exc.filename}: " if exc.filename else ""
            click.echo(f"{name}: error: {where}{exc.strerror or exc}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        except RuntimeError as exc:
            click.echo(f"{name}: error: {exc}", err=True)
            sys.exit(1)

    return wrapper


def build_run_config(config_file: str | None, sets: Sequence[str], **keys: Any) -> Config:
    """Config file (or defaults) <- --set overrides <- the dotted `keys` that were given.

    keys use "__" for "." (task__name="peg_insertion"); None values are left out.
    """
    given = [f"{k.replace('__', '.')}={v}" for k, v in keys.items() if v is not None]
    return load_config(config_file, [*sets, *given])


config_option = click.option(
    "--config", "config_file", default=None, help="YAML config file or preset name (default: built-in defaults)."
)
set_option = click.option(
    "--set",
    "sets",
    multiple=True,
    metavar="KEY=VALUE",
    help="Dotted config override, repeatable (e.g. task.max_steps=100).",
)
