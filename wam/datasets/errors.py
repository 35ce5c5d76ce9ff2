"""The one error type of dataset import and export."""

from __future__ import annotations


class DatasetError(ValueError):
    """A dataset, key map or output path that does not fit; the message names the file, and
    where it applies the feature and the episode (the CLI prints it as one paragraph, exit 2)."""
