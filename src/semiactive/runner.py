"""The real-time trial on a robot (real or mock) over RTDE.

Sequence: connect + preflight (refusal -> exit 2) -> zero the sensor with the robot still
(phase 0: mean of ``sensor.bias_samples`` wrenches, subtracted from then on) -> arm the
watchdog -> approach / contact / hold / retract through :class:`ContactPipeline` -> done.

Per cycle (monotonic deadlines, ``time.sleep`` so that the sensor thread runs): read the robot,
take the newest sensor sample (``force_t = t_host - sensor.latency``), project the
bias-free wrench on the axis ``F = -axis . (R @ f)``, build a :class:`Measurement`, step the
pipeline, send ``speedL`` (or stop), record a row in the simulator's layout.

Every exit path (end, supervisor stop, exception, SIGINT/SIGTERM -> ``interrupted``) sends
``speedStop`` first, retracts only when that is safe (never after ``NO_RETRACT`` reasons),
then writes ``summary.json`` and ``trial.json``. Exit codes: 0 completed, 1 supervisor or
fault stop, 2 refusal before motion (unreachable robot, robot not ready, bad sensor setup).
"""

from __future__ import annotations

import json
import math
import os
import platform
import random
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
from pathlib import Path

import numpy as np

from . import __version__, safety
from .config import Config, ConfigError
from .hardware.ur_backend import RobotError, URBackend, parse_version
from .metrics import percentiles, trial_metrics
from .pipeline import (
    PHASE_DONE,
    PHASE_NAMES,
    PHASE_RETRACT,
    PHASE_STOPPED,
    PHASE_ZERO,
    RETRACT_GAIN,
    ContactPipeline,
    build_estimator,
)
from .recorder import COLUMNS, CsvRecorder, read_csv, write_json
from .safety import Measurement
from .sim import _row

EXIT_OK, EXIT_STOPPED, EXIT_REFUSED = 0, 1, 2
RETRACT_TIMEOUT = 15.0  # s


class _Row:
    """Minimal stand-in for a CycleResult in rows written outside the pipeline."""

    def __init__(self, phase, est, v=0.0, x=math.nan):
        self.phase, self.estimate, self.v_cmd, self.x = phase, est, v, x
        self.f_c = self.bv = self.x_d = 0.0
        self.x_fd = math.nan
        self.in_contact = False


def open_sensor(cfg: Config, robot_host: str):
    """The force sensor driver named by ``sensor.kind`` (opened). Raises ValueError."""
    sc = cfg.sensor
    if sc.kind == "udp":
        from .hardware.optoforce_driver import UdpRdtDriver

        drv = UdpRdtDriver(sc.host or robot_host, sc.port, sc.rate_hz, sc.filter_code,
                           bias=False)
    elif sc.kind == "usb":
        from .hardware.optoforce_driver import UsbDaqDriver

        if not sc.serial_port or sc.sensitivities is None:
            raise ValueError("sensor.kind usb needs sensor.serial_port and sensor.sensitivities")
        drv = UsbDaqDriver(sc.serial_port, sc.sensitivities, sc.rate_hz, sc.filter_code,
                           zero=False)
    else:
        raise ValueError("sensor.kind: 'sim' is for simulate; a run needs udp or usb")
    try:
        drv.open()
    except (OSError, TimeoutError) as e:
        raise ValueError(f"sensor ({sc.kind}): {e}") from None
    return drv


def _versions() -> dict:
    out = {"python": platform.python_version(), "semiactive": __version__}
    try:
        from importlib.metadata import version

        for pkg in ("ur_rtde", "numpy", "scipy", "pyyaml", "pyserial"):
            try:
                out[pkg] = version(pkg)
            except Exception:  # noqa: BLE001 - not installed
                out[pkg] = None
    except ImportError:  # pragma: no cover
        pass
    return out


class _Signals:
    """SIGINT/SIGTERM -> a flag (main thread only); restored on exit."""

    def __init__(self) -> None:
        self.hit: int | None = None
        self._old: dict = {}

    def __enter__(self) -> _Signals:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.hit = signum

    def __exit__(self, *exc) -> None:
        for sig, h in self._old.items():
            signal.signal(sig, h)


def _progress(res, force, s, t) -> None:
    k = res.estimate.k
    sys.stderr.write(f"\r[{t:6.2f} s] {PHASE_NAMES.get(res.phase, res.phase):8s} "
                     f"F={force:7.2f} N  s={s * 1000:7.2f} mm  k_hat={k:8.1f} N/m ")
    sys.stderr.flush()


def run_trial(cfg: Config, host: str, out_dir: str | Path, confirm: bool = True,
              progress: bool = True) -> tuple[int, dict]:
    """Run one trial on the robot at ``host``; write ``out_dir``. Returns (exit code, summary).

    ``confirm=False`` asks on stdin before moving (``--yes`` gives True)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    period = 1.0 / cfg.trial.rate_hz
    robot = URBackend(host, cfg.trial.rate_hz, cfg.robot)
    sensor = None
    try:
        try:
            robot.connect()
            robot.preflight()
        except RobotError as e:
            return EXIT_REFUSED, {"mode": "run", "error": str(e)}
        try:
            sensor = open_sensor(cfg, host)
        except ValueError as e:
            return EXIT_REFUSED, {"mode": "run", "error": str(e)}
        if not confirm:
            ans = input(f"move robot {host} along {cfg.robot.axis}? [y/N] ")
            if ans.strip().lower() not in ("y", "yes"):
                return EXIT_REFUSED, {"mode": "run", "error": "not confirmed"}
        return _run(cfg, robot, sensor, out, period, progress)
    finally:
        if sensor is not None:
            sensor.close()
        robot.close()


def _run(cfg: Config, robot: URBackend, sensor, out: Path, period: float, progress: bool
         ) -> tuple[int, dict]:
    axis = np.array(cfg.robot.axis, dtype=float)
    axis_l = axis.tolist()
    rot = np.array(cfg.sensor.rotation, dtype=float)
    proj = -(axis @ rot)  # F = proj . f_sensor[:3]
    latency = cfg.sensor.latency
    fd = cfg.controller.force_setpoint
    estimator = build_estimator(cfg)
    rec = CsvRecorder(out / "trial.csv")
    stop_reason: str | None = None
    error: str | None = None
    t0 = time.monotonic()
    periods: list[float] = []
    step_us: list[float] = []
    overruns = 0
    bias = np.zeros(6)
    start = robot.read()
    start_pose = np.array(start.pose[:3])
    pipe = None
    last_progress = 0.0
    stopped_sent = False
    speedstop_t = None

    def measure(st, sample):
        s = float((np.array(st.pose[:3]) - start_pose) @ axis)
        sdot = float(np.array(st.speed[:3]) @ axis)
        if sample is None:
            return s, sdot, 0.0, -math.inf, False, [math.nan] * 6, math.nan
        w = np.asarray(sample.wrench, dtype=float) - bias
        f = float(proj @ w[:3])
        wb = np.concatenate([rot @ w[:3], rot @ w[3:]]).tolist()
        return s, sdot, f, sample.t_host - latency - t0, bool(sample.valid), wb, \
            time.monotonic() - sample.t_host + latency

    with _Signals() as sigs:
        try:
            # ---- phase 0: zero the sensor with the robot still
            need = cfg.sensor.bias_samples
            acc: list[np.ndarray] = []
            last_counter = None
            deadline = time.monotonic() + max(3.0, 3 * need / cfg.sensor.rate_hz)
            est0 = estimator.estimate
            while len(acc) < need:
                if time.monotonic() > deadline:
                    stop_reason = safety.SENSOR_STALE
                    break
                if sigs.hit:
                    stop_reason = safety.INTERRUPTED
                    break
                sample = sensor.latest()
                if sample is not None and sample.counter != last_counter and sample.valid:
                    last_counter = sample.counter
                    acc.append(np.asarray(sample.wrench, dtype=float))
                st = robot.read()
                if not st.connected or st.protective_stop:
                    stop_reason = safety.PROTECTIVE_STOP if st.protective_stop \
                        else safety.ROBOT_DISCONNECTED
                    break
                robot.kick()
                s, sdot, f, ft, ok, wb, age = measure(st, sample)
                rec.write(_row(time.monotonic() - t0, st.pose, st.speed, wb, axis_l, 0.0, s,
                               sdot, f, _Row(PHASE_ZERO, est0), fd, age, 0.0))
                time.sleep(period)
            if acc:
                bias = np.mean(acc, axis=0)
            # ---- the trial
            if stop_reason is None:
                robot.arm_watchdog()
                tstart = time.monotonic()
                pipe = ContactPipeline(cfg, estimator, start_time=tstart - t0)
                deadline = tstart
                prev = None
                while True:
                    now = time.monotonic()
                    late = now - deadline > period
                    if prev is not None:
                        periods.append(now - prev)
                    prev = now
                    if late:
                        overruns += 1
                        deadline = now  # re-anchor: do not burst to catch up
                    if pipe.supervisor.cycle_timing(late) is not None:
                        pipe.stop(safety.OVERRUN)
                    if sigs.hit:
                        pipe.stop(safety.INTERRUPTED)
                    st = robot.read()
                    sample = sensor.latest()
                    s, sdot, f, ft, ok, wb, age = measure(st, sample)
                    t = now - t0
                    m = Measurement(t, s, sdot, f, ft, ok, robot_ok=st.connected
                                    and st.program_running, protective_stop=st.protective_stop)
                    c0 = time.perf_counter_ns()
                    res = pipe.step(m)
                    dus = (time.perf_counter_ns() - c0) / 1000.0
                    step_us.append(dus)
                    if res.phase in (PHASE_STOPPED, PHASE_DONE):
                        robot.speed_stop()
                        stopped_sent = True
                        speedstop_t = time.monotonic()
                        rec.write(_row(t, st.pose, st.speed, wb, axis_l, 0.0, s, sdot, f, res,
                                       fd, age, dus))
                        stop_reason = pipe.stop_reason
                        break
                    if not robot.speed_l(res.v_cmd):
                        st2 = robot.read()
                        pipe.stop(safety.PROTECTIVE_STOP if st2.protective_stop
                                  else safety.ROBOT_DISCONNECTED)
                    rec.write(_row(t, st.pose, st.speed, wb, axis_l, res.v_cmd, s, sdot, f,
                                   res, fd, age, dus))
                    if progress and now - last_progress >= 0.5:
                        last_progress = now
                        _progress(res, f, s, t)
                    deadline += period
                    delay = deadline - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
        except BaseException as e:  # noqa: BLE001 - every exit path stops the robot
            if not stopped_sent:
                robot.speed_stop()
                stopped_sent = True
                speedstop_t = time.monotonic()
            if isinstance(e, KeyboardInterrupt):
                stop_reason = safety.INTERRUPTED
            else:
                stop_reason = safety.INTERNAL_ERROR
                error = "".join(traceback.format_exception_only(type(e), e)).strip()
                traceback.print_exc(file=sys.stderr)
        finally:
            if not stopped_sent:
                robot.speed_stop()
                speedstop_t = time.monotonic()
            if stop_reason is None:
                stop_reason = safety.INTERNAL_ERROR
            if progress:
                sys.stderr.write("\n")
            retracted = False
            try:
                if stop_reason not in safety.NO_RETRACT and stop_reason != safety.COMPLETED:
                    retracted = _retract(cfg, robot, rec, start_pose, axis, axis_l, period,
                                         t0, estimator, fd, sigs)
            except BaseException as e:  # noqa: BLE001
                robot.speed_stop()
                error = error or f"retract: {e!r}"
            robot.stop_script()
            rec.close()

    cols = read_csv(out / "trial.csv")
    trial_rows = cols["phase"] != PHASE_ZERO
    tc = {k: v[trial_rows] for k, v in cols.items()}
    summary = {"mode": "run", "stop_reason": stop_reason}
    summary.update(trial_metrics(tc, fd) if tc["timestamp"].size else {"samples": 0})
    pp = percentiles(np.array(periods) * 1000.0, (50, 99))
    sp = percentiles(step_us, (50, 99))
    summary["loop"] = {"rate_hz": cfg.trial.rate_hz, "period_ms_p50": pp[0],
                       "period_ms_p99": pp[1],
                       "period_ms_max": float(np.max(periods) * 1000.0) if periods else None,
                       "overruns": overruns, "step_us_p50": sp[0], "step_us_p99": sp[1]}
    summary["robot"] = robot.host
    summary["controller_version"] = parse_version(robot.controller_version)
    summary["retracted"] = retracted
    summary["speedstop_t"] = speedstop_t
    if error:
        summary["error"] = error
    write_json(out / "summary.json", summary)
    write_json(out / "trial.json", {
        "config_name": cfg.name, "config": cfg.to_dict(), "versions": _versions(),
        "robot": {"host": robot.host, "controller_version": robot.controller_version,
                  "commands_failed": robot.commands_failed},
        "sensor": {"serial": sensor.serial_number(), "settings": sensor.settings(),
                   "stats": sensor.stats(), "bias": bias.tolist()},
        "columns": list(COLUMNS)})
    return (EXIT_OK if stop_reason == safety.COMPLETED else EXIT_STOPPED), summary


def _retract(cfg, robot, rec, start_pose, axis, axis_l, period, t0, estimator, fd, sigs
             ) -> bool:
    """Back to the start pose after a stop that allows it; logged as phase 3 rows."""
    if not robot.reachable():
        return False
    tc = cfg.trial
    v = 0.0
    sigs.hit = None
    t_end = time.monotonic() + RETRACT_TIMEOUT
    deadline = time.monotonic()
    while time.monotonic() < t_end and not sigs.hit:
        st = robot.read()
        if not st.connected or st.protective_stop:
            break
        s = float((np.array(st.pose[:3]) - start_pose) @ axis)
        sdot = float(np.array(st.speed[:3]) @ axis)
        if abs(s) < 5e-4 and abs(sdot) < 2e-3:
            robot.speed_stop()
            return True
        want = -max(-tc.retract_speed, min(tc.retract_speed, RETRACT_GAIN * s))
        dv = tc.approach_accel * period
        v = max(v - dv, min(v + dv, want))
        if not robot.speed_l(v):
            break
        rec.write(_row(time.monotonic() - t0, st.pose, st.speed, [math.nan] * 6, axis_l, v, s,
                       sdot, math.nan, _Row(PHASE_RETRACT, estimator.estimate, v), fd,
                       math.nan, 0.0))
        deadline += period
        time.sleep(max(0.0, deadline - time.monotonic()))
    robot.speed_stop()
    return False


# ---------------------------------------------------------------- mock in another process
_MOCK_CODE = """
import json, sys
from semiactive import config
from semiactive.mock.controller import run_mock
a = json.loads(sys.argv[1])
cfg = config.from_dict(a["config"], "mock")
sys.exit(run_mock(cfg, host=a["host"], faults=a["faults"], events_path=a["events"],
                  sensor="udp"))
"""


def _port_free(host: str, port: int) -> bool:
    s = socket.socket()
    try:
        s.bind((host, port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def free_loopback(ports=(30004, 29999, 30003)) -> str:
    """A loopback address 127.0.0.x (x in 100..250) whose mock ports are free."""
    for _ in range(200):
        host = f"127.0.0.{random.randint(100, 250)}"
        if all(_port_free(host, p) for p in ports):
            return host
    raise RuntimeError("no free loopback address for the mock")


class MockProcess:
    """``MockUR`` served by :func:`semiactive.mock.controller.run_mock` in a child process.

    ``ur_rtde`` holds the GIL in its blocking calls, so the Python mock cannot share the
    client's process. Context manager; ``.host``; ``.events()`` reads ``events_path``."""

    def __init__(self, cfg: Config, host: str | None = None, faults=(),
                 events_path: str | Path | None = None, ready_timeout: float = 10.0) -> None:
        self.cfg, self.host, self.faults = cfg, host or free_loopback(), list(faults)
        self.events_path = str(events_path) if events_path else None
        self.ready_timeout = ready_timeout
        self.proc: subprocess.Popen | None = None
        self.banner = ""

    def __enter__(self) -> MockProcess:
        arg = json.dumps({"config": self.cfg.to_dict(), "host": self.host,
                          "faults": self.faults, "events": self.events_path})
        env = dict(os.environ)
        src = str(Path(__file__).resolve().parents[1])
        env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
        self.proc = subprocess.Popen([sys.executable, "-u", "-c", _MOCK_CODE, arg],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, env=env)
        self.banner = self.proc.stdout.readline().strip()  # "mock UR10 ..." once serving
        if self.proc.poll() is not None or not self.banner.startswith("mock UR10"):
            rest = self.proc.stdout.read() if self.proc.poll() is not None else ""
            self.__exit__()
            raise RuntimeError(f"mock did not start: {self.banner} {rest}".strip())
        return self

    def __exit__(self, *exc) -> None:
        p, self.proc = self.proc, None
        if p is None:
            return
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(5.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        if p.stdout:
            p.stdout.close()

    def events(self) -> list[dict]:
        if not self.events_path or not os.path.exists(self.events_path):
            return []
        with open(self.events_path) as f:
            return [json.loads(line) for line in f if line.strip()]


def default_config_path() -> Path:
    return Path(__file__).resolve().parents[2] / "config" / "balloon.yaml"


def load_demo_config(overrides: list[str] | None = None) -> Config:
    from . import config as config_mod

    p = default_config_path()
    if p.exists():
        return config_mod.load(p, overrides)
    return config_mod.from_dict({"sensor": {"kind": "udp"}}, "balloon", overrides)


def demo(out_dir: str | Path = "demo_trial", overrides: list[str] | None = None,
         progress: bool = True) -> int:
    """The embedded default: mock UR + mock sensor on a free loopback address, the balloon
    trial through ``ur_rtde``, the summary on stdout. Returns the exit code."""
    try:
        cfg = load_demo_config(overrides)
    except ConfigError as e:
        print(str(e), file=sys.stderr)
        return EXIT_REFUSED
    with MockProcess(cfg) as mock:
        print(mock.banner, file=sys.stderr)
        code, summary = run_trial(cfg, mock.host, out_dir, confirm=True, progress=progress)
    if code == EXIT_REFUSED:
        print(summary.get("error", "refused"), file=sys.stderr)
        return code
    print(json.dumps(summary, indent=2, default=str))
    return code
