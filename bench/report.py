"""Shared by the benchmarks: device names, git commit, and appending a table to bench/RESULTS.md."""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
import tempfile
from pathlib import Path

RESULTS = Path(__file__).with_name("RESULTS.md")


def git_commit() -> str:
    """The checkout's commit (+dirty); SPHCORE_GIT_COMMIT where there is no git (the GPU machine)."""
    if os.environ.get("SPHCORE_GIT_COMMIT"):
        return os.environ["SPHCORE_GIT_COMMIT"]
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).parent, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, cwd=Path(__file__).parent).stdout.strip()
        return out + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def device_name(backend: str) -> str:
    """What a backend runs on, for a RESULTS.md entry: the CPU and its threads, or the GPU and its build."""
    import sphcore
    from sphcore import _core

    info = sphcore.build_info()
    if backend == "cpu":
        return f"CPU: {cpu_name()}, {info['openmp_threads']} OpenMP threads"
    return f"GPU: {_core.cuda_device_name()} ({info['cuda']})"


def markdown_table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def append_results(title: str, devices: str, table: str, notes: str = "") -> None:
    """Append one dated section to RESULTS.md, atomically (temp file + rename)."""
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    section = f"\n## {title} ({stamp}, commit {git_commit()})\n\n{devices}\n\n{table}\n"
    if notes:
        section += f"\n{notes}\n"
    old = RESULTS.read_text() if RESULTS.exists() else "# Benchmark results\n\nAppended by the scripts in bench/.\n"
    fd, tmp = tempfile.mkstemp(dir=RESULTS.parent, prefix=".RESULTS.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(old + section)
    os.replace(tmp, RESULTS)
