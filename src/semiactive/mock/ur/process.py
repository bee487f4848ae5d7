"""The one way to run the mock controller for a client in this process: a child process.

``ur_rtde``'s constructors hold the Python GIL while they block on the handshake, so a mock
served by a thread of the client's own process deadlocks. :class:`MockProcess` runs a
:class:`~semiactive.mock.ur.server.MockServer` in a child interpreter and talks to it over a
socket pair (:mod:`semiactive.mock.ur.rpc`); its API reads like an in-process object.
:func:`free_loopback` picks an address whose controller ports are free.
"""

from __future__ import annotations

import os
import queue
import random
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterable
from typing import Any

import numpy as np

from semiactive.config import Config
from semiactive.mock.ur.events import EventLog, WaitsForEvents
from semiactive.mock.ur.faults import parse_fault
from semiactive.mock.ur.machine import UNLOCK_DELAY
from semiactive.mock.ur.profiles import PROFILES
from semiactive.models.robot import WorkCell
from semiactive.worlds.ur_constants import (
    DASHBOARD_PORT,
    PRIMARY_PORT,
    REALTIME_PORT,
    RTDE_PORT,
    SECONDARY_PORT,
)

CONTROLLER_PORTS = (PRIMARY_PORT, SECONDARY_PORT, REALTIME_PORT, RTDE_PORT, DASHBOARD_PORT)
FREE_HOSTS = range(180, 251)  # 127.0.0.x handed out by free_loopback (tests use fixed others)


def _port_free(host: str, port: int) -> bool:
    s = socket.socket()
    try:
        s.bind((host, port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def free_loopback(ports: Iterable[int] = CONTROLLER_PORTS) -> str:
    """A loopback address 127.0.0.x (x in 180..250, clear of the tests' fixed addresses)
    on which every one of ``ports`` is free."""
    ports = tuple(ports)
    for _ in range(200):
        host = f"127.0.0.{random.choice(FREE_HOSTS)}"
        if all(_port_free(host, p) for p in ports):
            return host
    raise RuntimeError("no free loopback address for the mock")


def private_loopback(ports: Iterable[int] = CONTROLLER_PORTS) -> str:
    """A random loopback address in 127.64.0.0 - 127.127.255.255 (no fixed test address is
    there) on which every one of ``ports`` is free: for tests that many processes on one
    machine may run at the same time (a clash of two runs is about 1 in 4 million)."""
    ports = tuple(ports)
    rng = random.SystemRandom()
    for _ in range(200):
        host = f"127.{rng.randint(64, 127)}.{rng.randint(0, 255)}.{rng.randint(1, 254)}"
        if all(_port_free(host, p) for p in ports):
            return host
    raise RuntimeError("no free loopback address for the mock")


class MockProcess(WaitsForEvents):
    """The mock UR10 controller served by a child process; context manager.

    ``host`` (default: :func:`free_loopback`), ``banner`` (what is served where),
    ``events()`` (every event so far, synchronised with the child; also written to
    ``events_path`` as JSON lines), ``truth`` (a snapshot copy of the :class:`WorkCell`),
    ``t0`` (monotonic time of tick 0; monotonic clocks agree across processes), ``period``,
    ``version``, ``profile``, ``sensor_port``, ``pid``. ``nice``: added to the child's
    niceness (negative needs privileges; ignored if refused). ``realtime`` (default on): the
    child's threads run SCHED_FIFO (priority :data:`~semiactive.mock.ur.rpc.MOCK_PRIORITY`, below
    the runner's) when the OS allows, as a UR controller's real-time OS keeps its tick
    whatever else the PC does; refused: normal scheduling (``realtime_granted`` says which).
    Measured on 2 cores (tools/bench_mock.py, CB3, 20 s): beside two CPU hogs the worst tick
    lateness was 7.6 ms at normal priority and 2.1 ms under SCHED_FIFO; beside about four,
    9 ticks more than a period late (worst 8.2 ms) against none (worst 0.25 ms).
    ``programs_dir`` and
    ``unlock_delay`` as :class:`~semiactive.mock.ur.server.MockServer`.
    """

    def __init__(self, cfg: Config, host: str | None = None, faults: Iterable[str] = (),
                 events_path: str | os.PathLike | None = None, sensor: str = "udp",
                 *, startup_timeout: float = 30.0, nice: int | None = None,
                 realtime: bool = True,
                 programs_dir: str | None = None, unlock_delay: float = UNLOCK_DELAY) -> None:
        if sensor not in ("udp", "usb", "none"):
            raise ValueError(f"sensor must be udp, usb or none, got {sensor!r}")
        self.faults = list(faults)
        for f in self.faults:
            parse_fault(f)
        self.cfg = cfg
        self.host = host or free_loopback()
        self.events_path = str(events_path) if events_path else None
        self.sensor_kind = sensor
        self.programs_dir = programs_dir
        self.unlock_delay = unlock_delay
        self.profile = PROFILES[cfg.robot.profile]
        self.version: tuple[int, ...] = self.profile.version
        self.period = float(cfg.robot_period())
        self.rate = 1.0 / self.period
        self.startup_timeout = startup_timeout
        self.nice = nice
        self.realtime = realtime
        self.realtime_granted: str | None = None
        self.lock = threading.RLock()  # for ``with mock.lock:`` readers of snapshots
        self.banner = ""
        self.t0 = 0.0
        self.sensor_port: int | str | None = None
        self.pid: int | None = None
        self._log = EventLog()
        self._proc: subprocess.Popen | None = None
        self._conn: Any = None
        self._reader: threading.Thread | None = None
        self._replies: queue.SimpleQueue = queue.SimpleQueue()
        self._call_lock = threading.Lock()
        self._rid = 0

    def __enter__(self) -> MockProcess:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> None:
        """Spawn the child and wait until its ports are bound. Raises OSError on failure."""
        if self._proc is not None:
            return
        from multiprocessing.connection import Connection

        mine, theirs = socket.socketpair()
        here = os.path.abspath(__file__)
        src = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(here))))
        env = dict(os.environ)
        env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH")
                                   else "")
        code = ("import sys; from semiactive.mock.ur.rpc import child_main; "
                f"sys.exit(child_main({theirs.fileno()}))")
        try:
            self._proc = subprocess.Popen([sys.executable, "-c", code],
                                          pass_fds=[theirs.fileno()], env=env)
        finally:
            theirs.close()
        self._conn = Connection(mine.detach())
        self._reader = threading.Thread(target=self._read, name=f"mock-ur-reader-{self.host}",
                                        daemon=True)
        self._reader.start()
        self._conn.send({"cfg": self.cfg, "host": self.host, "faults": self.faults,
                         "events_path": self.events_path, "sensor": self.sensor_kind,
                         "programs_dir": self.programs_dir, "unlock_delay": self.unlock_delay,
                         "nice": self.nice, "realtime": self.realtime})
        try:
            msg = self._replies.get(timeout=self.startup_timeout)
        except queue.Empty:
            msg = ("error", f"no answer within {self.startup_timeout} s")
        if msg[0] != "ready":
            self._kill()
            raise OSError(f"mock UR on {self.host} failed to start: {msg[1]}")
        info = msg[1]
        self.realtime_granted = info.get("realtime")
        self.t0 = info["t0"]
        self.period = info["period"]
        self.rate = 1.0 / self.period
        self.version = tuple(info["version"])
        self.sensor_port = info["sensor_port"]
        self.sensor_kind = info["sensor"]
        self.pid = info["pid"]
        self.banner = info["banner"]

    def _read(self) -> None:
        conn = self._conn
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                self._replies.put(("error", "mock process exited"))
                return
            if msg[0] == "event":
                self._log.append(msg[1])
            elif msg[0] == "reply":
                self._replies.put((msg[1], msg[2]))
            else:  # ready / error / stopped
                self._replies.put(msg)

    def stop(self) -> None:
        """Stop the child: it closes every socket and joins its threads. Idempotent."""
        if self._proc is None:
            return
        with self._call_lock:
            try:
                self._conn.send((0, "stop", ()))
                deadline = time.monotonic() + 5.0
                while time.monotonic() < deadline:
                    msg = self._replies.get(timeout=max(0.01, deadline - time.monotonic()))
                    if msg[0] in ("stopped", "error"):
                        break
            except (OSError, queue.Empty):
                pass
        self._kill()

    def _kill(self) -> None:
        proc, self._proc = self._proc, None
        if proc is not None:
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5.0)
        if self._conn is not None:
            self._conn.close()
        if self._reader is not None:
            self._reader.join(timeout=2.0)
            self._reader = None
        self._conn = None

    def _call(self, op: str, *args: Any, timeout: float = 10.0) -> Any:
        with self._call_lock:
            if self._proc is None or self._conn is None:
                raise RuntimeError("mock UR is not running")
            self._rid += 1
            rid = self._rid
            try:
                self._conn.send((rid, op, args))
            except OSError as e:
                raise RuntimeError(f"mock UR is gone: {e}") from None
            deadline = time.monotonic() + timeout
            while True:
                try:
                    msg = self._replies.get(timeout=max(0.0, deadline - time.monotonic()))
                except queue.Empty:
                    raise RuntimeError(f"mock UR did not answer {op!r}") from None
                if msg[0] == rid:
                    status, value = msg[1]
                    break
                if msg[0] == "error":
                    raise RuntimeError(f"mock UR {op!r}: {msg[1]}")
        if status != "ok":
            raise RuntimeError(f"mock UR {op!r}: {value}")
        return value

    # --- state
    @property
    def truth(self) -> WorkCell:
        """A snapshot copy of the work cell (pose, speed, target, contact, surface)."""
        return self._call("truth")

    def status(self) -> dict:
        """Plain-data controller state (modes, program, counters, registers)."""
        return self._call("status")

    @property
    def runtime_state(self) -> int:
        return self.status()["runtime_state"]

    @property
    def program_running(self) -> bool:
        return self.status()["program_running"]

    @property
    def protective_stopped(self) -> bool:
        return self.status()["protective_stopped"]

    @property
    def speedl_count(self) -> int:
        return self.status()["speedl_count"]

    @property
    def malformed(self) -> int:
        return self.status()["malformed"]

    @property
    def serving(self) -> bool:
        """The child's I/O thread is alive (False after a dashboard ``shutdown``)."""
        return self._call("serving")

    def value(self, name: str) -> tuple:
        """Current value of RTDE output ``name`` (tuple of scalars)."""
        return self._call("value", name)

    def clock(self) -> float:
        """Seconds since tick 0, the scale of the RTDE ``timestamp``."""
        return time.monotonic() - self.t0

    def penetration(self) -> float:
        return self._call("penetration")

    def contact_force(self) -> float:
        """Force [N] along the contact axis (surface plus any force-spike obstacle)."""
        return self._call("contact_force")

    def tcp_pose(self) -> np.ndarray:
        return self._call("tcp_pose")

    def tcp_speed(self) -> np.ndarray:
        return self._call("tcp_speed")

    def last_script(self) -> str:
        """The last program received on the script port."""
        return self._call("last_script")

    def cpu_time(self) -> float:
        """CPU seconds used by the mock process (all its threads)."""
        return self._call("cpu")

    # --- drills
    def set_protective_stop(self, on: bool = True) -> None:
        self._call("set_protective_stop", on)

    def set_remote_control(self, on: bool = True) -> None:
        """Flip the pendant's remote / local control switch."""
        self._call("set_remote_control", on)

    def inject(self, kind: str) -> None:
        """Trigger a fault now (``sensor-stall``, ``protective-stop``, ...)."""
        parse_fault(kind)
        self._call("inject", kind)

    def drop_rtde(self) -> None:
        self._call("drop_rtde")

    def set_sensor(self, stall: bool | None = None, overload: bool | None = None) -> None:
        self._call("set_sensor", stall, overload)

    # --- events
    def sync_events(self) -> None:
        """Wait until every event the mock emitted so far is in :meth:`events`."""
        if self._proc is not None:
            self._call("ping")

    def _synced(self) -> None:
        try:
            self.sync_events()
        except RuntimeError:
            pass

    def events(self) -> list[dict]:
        """Every event so far (synchronised with the child first)."""
        self._synced()
        return self._log.all()

    def events_named(self, name: str) -> list[dict]:
        """Events called ``name`` (synchronised with the child first)."""
        self._synced()
        return self._log.named(name)
