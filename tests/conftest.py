"""Session-wide test environment.

Flight records are on by default (``record_dir: auto`` -> ``$XDG_STATE_HOME/precland/records``):
every test process and every daemon it starts writes them into one temporary state directory
per test process, removed at the end, never into the repository or the user's home.
"""

from __future__ import annotations

import os
import shutil
import tempfile

_STATE_DIR: str | None = None


def pytest_configure(config) -> None:  # noqa: ARG001 - pytest hook signature
    global _STATE_DIR
    _STATE_DIR = tempfile.mkdtemp(prefix="precland-test-state-")
    os.environ["XDG_STATE_HOME"] = _STATE_DIR
    os.environ.pop("STATE_DIRECTORY", None)  # a test run inside a systemd unit must not write its records


def pytest_unconfigure(config) -> None:  # noqa: ARG001
    if _STATE_DIR:
        shutil.rmtree(_STATE_DIR, ignore_errors=True)
