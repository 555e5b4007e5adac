"""Error types that the command line catches, importable without torch."""

from __future__ import annotations


class CheckpointError(ValueError):
    """A checkpoint that cannot be used here; the message names the file and the reason."""
