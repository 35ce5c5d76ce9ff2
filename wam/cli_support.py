"""Shared pieces of the `wam` subcommands: the one error policy and the config options.

Bad input (an unknown task or key, a sweep or report file that does not fit, a store or
checkpoint that does not fit, an unreachable tracking store, an unwritable output path) prints
one paragraph to stderr, `<command>: error: <what, where, expected>`, and exits with code 2,
never a traceback; a RuntimeError (an expert that keeps failing, a NaN loss) exits with code 1.
Every subcommand (demos, train, eval, sweep, report, latency) is wrapped in `clean_errors`.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import Any, NoReturn

import click

EXIT_BAD_INPUT = 2


def fail(text: str, code: int = EXIT_BAD_INPUT) -> NoReturn:
    """`<command path>: error: <text>` on stderr, then exit with `code`."""
    click.echo(f"{click.get_current_context().command_path}: error: {text}", err=True)
    sys.exit(code)


def clean_errors(command: Callable[..., Any]) -> Callable[..., Any]:
    """ValueError (ConfigError, SweepError, ReportError, StoreError, TrackingError, shape
    mismatches) and OSError (a path that cannot be written) -> stderr paragraph, exit 2;
    RuntimeError -> stderr, exit 1. No traceback."""

    @functools.wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return command(*args, **kwargs)
        except ValueError as exc:
            fail(str(exc))
        except OSError as exc:
            where = f"{exc.filename}: " if exc.filename else ""
            fail(f"{where}{exc.strerror or exc}")
        except RuntimeError as exc:
            fail(str(exc), 1)

    return wrapper


def given(**keys: Any) -> list[str]:
    """Dotted KEY=VALUE overrides from the options that were given: keys use "__" for "."
    (task__name="peg_insertion" -> "task.name=peg_insertion"); None values are left out."""
    return [f"{k.replace('__', '.')}={v}" for k, v in keys.items() if v is not None]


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
