"""The child-process side of :class:`~semiactive.mock.ur.process.MockProcess`.

The parent sends one dict of :class:`~semiactive.mock.ur.server.MockServer` keyword
arguments, then requests ``(request id, op, args)``; the child answers
``("reply", id, ("ok", value) | ("err", text))``. Events travel as ``("event", record)``
on the same connection, in order, so a reply follows every event emitted before it.
Startup ends with ``("ready", info)`` or ``("error", text)``; shutdown with ``("stopped",)``.
"""

from __future__ import annotations

import gc
import os
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from semiactive.mock.ur.server import MockServer

#: op name -> what it does on the server
OPS: dict[str, Callable[..., Any]] = {
    "status": lambda s: s.status(),
    "truth": lambda s: s.truth_copy(),
    "value": lambda s, name: s.value(name),
    "penetration": lambda s: s.penetration(),
    "contact_force": lambda s: s.contact_force(),
    "tcp_pose": lambda s: s.tcp_pose(),
    "tcp_speed": lambda s: s.tcp_speed(),
    "set_protective_stop": lambda s, on: s.set_protective_stop(on),
    "inject": lambda s, kind: s.inject(kind),
    "set_remote_control": lambda s, on: s.set_remote_control(on),
    "drop_rtde": lambda s: s.drop_rtde(),
    "set_sensor": lambda s, stall, overload: s.set_sensor(stall, overload),
    "last_script": lambda s: s.last_script,
    "cpu": lambda s: time.process_time(),
    "serving": lambda s: s.serving,
    "ping": lambda s: None,
}


#: SCHED_FIFO priority of a real-time mock (below the runner's trial.realtime priority 50)
MOCK_PRIORITY = 40


def child_main(fd: int) -> int:
    """Entry point of the mock's child process: serve a :class:`MockServer` and answer the
    parent's requests over the inherited socket ``fd``; exit when the parent goes away."""
    from multiprocessing.connection import Connection

    conn = Connection(fd)
    out_lock = threading.Lock()

    def send(msg: tuple) -> None:
        with out_lock:
            conn.send(msg)

    try:
        kwargs = conn.recv()
    except (EOFError, OSError):
        return 1
    nice = kwargs.pop("nice", None)
    granted = "off"
    if kwargs.pop("realtime", False):
        # before any server thread exists: they inherit the policy (no priority inversion
        # through the GIL between a real-time tick and an ordinary session thread)
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(MOCK_PRIORITY))
            granted = f"SCHED_FIFO priority {MOCK_PRIORITY}"
        except (OSError, AttributeError) as e:
            granted = f"SCHED_FIFO refused ({getattr(e, 'strerror', None) or e})"
    if nice:
        try:
            os.nice(int(nice))
        except OSError:
            pass
    # events and replies share one FIFO, so a reply follows every event emitted before it
    out: queue.SimpleQueue = queue.SimpleQueue()
    try:
        server = MockServer(**kwargs, on_event=lambda rec: out.put(("event", rec)))
        gc.collect()
        gc.freeze()  # no long full collections of the import-time objects in the stream
        server.start()
    except Exception as e:
        send(("error", f"{type(e).__name__}: {e}"))
        return 1

    def forward() -> None:  # the I/O thread never blocks on the parent
        while True:
            msg = out.get()
            if msg is None:
                return
            try:
                send(msg)
            except OSError:
                return

    fwd = threading.Thread(target=forward, name="mock-ur-events", daemon=True)
    fwd.start()
    out.put(("ready", {"realtime": granted, "t0": server.t0, "period": server.period,
                       "version": server.version,
                       "sensor_port": server.sensor_port, "sensor": server.sensor_kind,
                       "pid": os.getpid(), "banner": server.banner()}))
    try:
        while True:
            try:
                rid, op, args = conn.recv()
            except (EOFError, OSError, ValueError, TypeError):
                break
            if op == "stop":
                break
            try:
                result: tuple = ("ok", OPS[op](server, *args))
            except Exception as e:
                result = ("err", f"{type(e).__name__}: {e}")
            out.put(("reply", rid, result))
    finally:
        server.stop()
        out.put(("stopped",))
        out.put(None)
        fwd.join(timeout=2.0)
    return 0
