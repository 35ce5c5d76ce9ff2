"""Outputs that appear whole or not at all.

`atomic_output(out, force, inputs)` yields a path to write in: `.<name>.<random>.partial/<name>`
beside `out`, on the same file system. When the block ends normally that path is renamed to
`out` (an existing `out` is replaced only with force=True, and only then); on any exception,
Ctrl-C included, the temporary folder is removed and `out` is left as it was.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from wam.datasets.errors import DatasetError


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


@contextmanager
def atomic_output(out: Path, force: bool, inputs: tuple[Path, ...] = ()) -> Iterator[Path]:
    out = Path(out)
    resolved = out.resolve()
    for source in inputs:
        source = Path(source).resolve()
        if _inside(resolved, source) or _inside(source, resolved):
            raise DatasetError(
                f"{out}: the output would overwrite or sit inside the input {source}; choose another path"
            )
    if (out.exists() or out.is_symlink()) and not force:
        raise DatasetError(f"{out}: already exists; give --force to replace it")
    if not out.parent.is_dir():
        raise DatasetError(f"{out.parent}: no such folder for the output {out.name}")
    folder = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
    try:
        yield folder / out.name
        if out.exists() or out.is_symlink():
            (folder / out.name).rename(folder / "new")
            out.rename(folder / out.name)  # the old output goes with the temporary folder
            (folder / "new").rename(out)
        else:
            (folder / out.name).rename(out)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
