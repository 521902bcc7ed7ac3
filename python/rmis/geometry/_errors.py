"""The one error of the file readers."""

from __future__ import annotations

from pathlib import Path


def fail(path: Path, msg: str) -> ValueError:
    """The error of a malformed file: its path, then the problem."""
    return ValueError(f"{path}: {msg}")
