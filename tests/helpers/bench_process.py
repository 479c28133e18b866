"""`bench <verb> ...` in a fresh Python process (`python -m benchmark.commands.cli`), output captured as text."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path


def bench_process(
    args: Sequence[str], *, env: Mapping[str, str] | None = None, cwd: Path | None = None, timeout: int = 600
) -> subprocess.CompletedProcess:
    """Run ``bench *args``; ``env`` replaces the environment (default: this process's)."""
    return subprocess.run(
        [sys.executable, "-m", "benchmark.commands.cli", *args],
        cwd=cwd,
        env=dict(os.environ if env is None else env),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
