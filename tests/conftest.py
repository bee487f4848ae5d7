"""Suite-wide rules.

The ``wire`` marker: a test that opens a socket, starts a process or sleeps in real time
carries it, so that ``pytest -m "not wire"`` is the fast, in-process part of the suite. The
rule is enforced, not remembered: an audit hook watches every test, and an unmarked test that
does one of those things fails with the event named.
"""

from __future__ import annotations

import os
import sys
import threading

import pytest

#: audit events that make a test a wire test (sockets, child processes, real-time sleeps)
WIRE_EVENTS = ("socket.__new__", "subprocess.Popen", "os.fork", "os.posix_spawn",
               "os.exec", "time.sleep")

_current: dict = {"test": None, "wire": True, "seen": None}


def _audit(event: str, args: tuple) -> None:
    if _current["wire"] or _current["seen"] is not None:
        return
    if threading.current_thread() is not threading.main_thread():
        return  # a thread another test left behind is not this test's doing
    if event in WIRE_EVENTS:
        if event == "time.sleep" and args and args[0] == 0:
            return  # a yield to other threads, not real time
        if event == "subprocess.Popen" and args and str(args[0]).endswith("git"):
            return  # the trial record's git revision: a quick local query
        _current["seen"] = event


sys.addaudithook(_audit)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "wire: opens sockets, starts processes or runs in real time "
                   "(deselect with -m 'not wire')")


def _watch(item: pytest.Item):
    _current.update(wire=item.get_closest_marker("wire") is not None, seen=None)
    outcome = yield
    seen = _current["seen"]
    _current.update(wire=True, seen=None)
    if seen is not None and outcome.excinfo is None:
        report = os.environ.get("SEMIACTIVE_WIRE_REPORT")
        if report:
            with open(report, "a") as f:
                f.write(f"{item.nodeid} {seen}\n")
            return
        pytest.fail(f"{item.nodeid} triggered '{seen}' but is not marked wire "
                    f"(tests/conftest.py)", pytrace=False)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item: pytest.Item):
    yield from _watch(item)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item: pytest.Item):
    yield from _watch(item)
