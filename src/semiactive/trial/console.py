"""What the operator sees while a trial runs: a live status line on a terminal, nothing
when stderr is not one; and ur_rtde's own console chatter routed into the trial's log file.

The loop only hands a snapshot to :meth:`LiveStatus.update` (an assignment); a separate thread
draws it with ``tqdm`` a few times a second, so a slow terminal never delays a cycle.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

from semiactive.core.pipeline import PHASE_NAMES

REFRESH_S = 0.25  # [s] the status line is redrawn at 4 Hz


class LiveStatus:
    """A one-line live status (phase, force, travel, k_hat, loop period) on a terminal.

    ``enabled`` None: on when ``stream`` is a terminal. Use as a context manager."""

    def __init__(self, stream=None, enabled: bool | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self._snap: tuple | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._bar = None
        self.draws = 0

    def update(self, res, force: float, s: float, t: float, period_ms: float | None = None
               ) -> None:
        """Record the newest cycle (cheap: called from the control loop)."""
        self._snap = (res.phase, force, s, res.estimate.k, t, period_ms)

    @staticmethod
    def text(snap: tuple) -> str:
        phase, force, s, k, t, period_ms = snap
        # the first cycle has no period yet: the field stays, so the line keeps its shape
        per = f"  T={period_ms:5.2f} ms" if period_ms is not None else "  T=   -- ms"
        return (f"[{t:6.2f} s] {PHASE_NAMES.get(int(phase), phase):8s} F={force:7.2f} N  "
                f"s={s * 1000:7.2f} mm  k_hat={k:8.1f} N/m{per}")

    def _draw(self) -> None:
        snap = self._snap
        if snap is not None and self._bar is not None:
            self._bar.set_description_str(self.text(snap), refresh=True)
            self.draws += 1

    def _run(self) -> None:
        while not self._stop.wait(REFRESH_S):
            self._draw()

    def __enter__(self) -> LiveStatus:
        if self.enabled:
            from tqdm import tqdm

            # the terminal's size, with a fallback for one that reports 0 x 0 (tqdm would
            # otherwise cut every line to nothing)
            size = shutil.get_terminal_size((120, 24))
            self._bar = tqdm(total=None, bar_format="{desc}", file=self.stream, leave=True,
                             ncols=max(size.columns, 80), nrows=max(size.lines, 10))
            self._thread = threading.Thread(target=self._run, name="live-status", daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)
        if self._bar is not None:
            self._draw()
            self._bar.close()
            self._bar = None


@contextlib.contextmanager
def native_output_to(path: Path) -> Iterator[None]:
    """Route what native code writes to file descriptors 1 and 2 (``ur_rtde``'s console
    messages, e.g. "RTDE control script is not running!") into ``path``, while Python's
    ``sys.stdout`` and ``sys.stderr`` keep writing to the operator's terminal."""
    for s in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            s.flush()
    saved = [os.dup(1), os.dup(2)]
    log = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    old = sys.stdout, sys.stderr
    sys.stdout = os.fdopen(os.dup(saved[0]), "w", buffering=1)
    sys.stderr = os.fdopen(os.dup(saved[1]), "w", buffering=1)
    os.dup2(log, 1)
    os.dup2(log, 2)
    try:
        yield
    finally:
        for s in (sys.stdout, sys.stderr):
            with contextlib.suppress(OSError, ValueError):
                s.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for f in (sys.stdout, sys.stderr):
            with contextlib.suppress(OSError, ValueError):
                f.close()
        sys.stdout, sys.stderr = old
        for fd in (*saved, log):
            os.close(fd)
        with contextlib.suppress(OSError):
            if path.stat().st_size == 0:
                path.unlink()


class Progress:
    """A progress bar for the long tools (``tools/reproduce_paper.py``, ``tools/claim_map.py``):
    tqdm on stderr with the time left, nothing when stderr is not a terminal but a line at
    the end. ``update(done, note)``; ``close(message)``."""

    def __init__(self, total: float, label: str = "progress", stream=None) -> None:
        from tqdm import tqdm

        self.stream = stream if stream is not None else sys.stderr
        self.label = label
        self._bar = tqdm(total=total, desc=label, file=self.stream,
                         disable=not self.stream.isatty(), leave=False)

    def update(self, done: float, note: str = "", force: bool = False) -> None:
        self._bar.n = done
        self._bar.set_postfix_str(note, refresh=force)

    def close(self, message: str | None = None) -> None:
        self._bar.close()
        if message:
            print(f"{self.label}: {message}", file=self.stream)
