"""Where a generated doc came from: the commit of the tree and whether src/, config/ or
tools/ differ from it (shared by the tools that write docs)."""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def git_state(root: Path = ROOT) -> tuple[str, bool]:
    """(short commit or ``unknown``, whether src/, config/ or tools/ have uncommitted
    changes)."""
    def git(*args: str) -> str:
        try:
            return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True,
                                  check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            return ""

    commit = git("rev-parse", "--short", "HEAD") or "unknown"
    return commit, bool(git("status", "--porcelain", "--", "src", "config", "tools"))
