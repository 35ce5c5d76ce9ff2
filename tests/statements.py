"""Counting the SQL statements a piece of code sends to a database store: how a test shows that
a read does not grow with the number of runs (a real sqlite store, SQLAlchemy's own events)."""

from __future__ import annotations

from sqlalchemy import event
from sqlalchemy.engine import Engine


class Statements:
    """Counts the statements every SQLAlchemy engine of this process executes inside the block."""

    def __enter__(self) -> Statements:
        self.count = 0
        event.listen(Engine, "before_cursor_execute", self._seen)
        return self

    def _seen(self, *args) -> None:
        self.count += 1

    def __exit__(self, *exc) -> None:
        event.remove(Engine, "before_cursor_execute", self._seen)
