"""Benchmark the mock UR controller against the real ur_rtde client.

e-Series profile (500 Hz): an ``RTDEReceiveInterface`` and an ``RTDEControlInterface``
sending ``speedL`` every cycle (paced by ``initPeriod``/``waitPeriod``). Reports packets
delivered vs expected (changes of ``getTimestamp`` seen by a fast poller thread), the age
of the newest state at the client (``monotonic() - (t0 + timestamp)``, p50/p99), the
``speedL`` call time (p50/p99) and the mock's CPU share (its child process). Then
``--latency N`` speed steps measure the command delay chain as a client sees it: from the
return of ``speedL`` to the first RTDE state whose ``target_TCP_speed`` carries the new
command (wire + the wait for the control script's next cycle + the wait for the next output
package + the client's receive), in ms and in controller periods.

    .venv/bin/python tools/bench_mock.py --seconds 30
"""

from __future__ import annotations

import argparse
import math
import random
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from semiactive import config  # noqa: E402
from semiactive.mock.ur.process import MockProcess  # noqa: E402
from semiactive.mock.ur.rawclient import RawRtdeClient  # noqa: E402


def pct(xs: list[float], p: float) -> float:
    if not xs:
        return math.nan
    s = sorted(xs)
    return s[min(len(s) - 1, int(round(p / 100.0 * (len(s) - 1))))]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--host", default="127.0.0.90")
    ap.add_argument("--config", default=str(ROOT / "config" / "balloon.yaml"))
    ap.add_argument("--profile", default="e-series", choices=("cb3", "e-series"))
    ap.add_argument("--control-hz", type=float, default=None,
                    help="speedL loop rate (default: the controller rate)")
    ap.add_argument("--poll-us", type=float, default=500.0, help="timestamp poll period")
    ap.add_argument("--no-raw", dest="raw", action="store_false",
                    help="no extra raw-socket client counting every data package")
    ap.add_argument("--latency", type=int, default=40, metavar="N",
                    help="speed steps for the command-delay measurement (0: skip)")
    ap.add_argument("--realtime", action="store_true",
                    help="run the mock's child SCHED_FIFO where the OS allows")
    ap.add_argument("--nice", type=int, default=0,
                    help="niceness increment of the mock process (e.g. -5, needs privileges)")
    a = ap.parse_args(argv)

    import rtde_control
    import rtde_receive

    cfg = config.load(a.config, [f"robot.profile={a.profile}"])
    with MockProcess(cfg, host=a.host, sensor="none", nice=a.nice or None,
                     realtime=a.realtime) as mock:
        print(f"mock scheduling: {mock.realtime_granted}")
        rate = mock.rate
        control_hz = a.control_hz or rate
        r = rtde_receive.RTDEReceiveInterface(a.host)
        c = rtde_control.RTDEControlInterface(a.host, control_hz)
        seen: list[tuple[float, float]] = []
        stop = threading.Event()

        def poll() -> None:
            last = None
            dt = a.poll_us * 1e-6
            while not stop.is_set():
                ts = r.getTimestamp()
                if ts != last:
                    seen.append((time.monotonic(), ts))
                    last = ts
                time.sleep(dt)

        raw_stamps: list[float] = []
        raw = RawRtdeClient(a.host) if a.raw else None

        def raw_read() -> None:  # every data package a plain socket client gets
            assert raw is not None
            raw.handshake(["timestamp"], rate)
            try:
                while not stop.is_set():
                    raw_stamps.append(raw.read_data()[0])
            except OSError:
                pass

        poller = threading.Thread(target=poll, daemon=True)
        raw_thread = threading.Thread(target=raw_read, daemon=True)
        if raw is not None:
            raw_thread.start()
        call: list[float] = []
        failures = 0
        time.sleep(0.2)
        cpu0, wall0 = mock.cpu_time(), time.monotonic()
        own0 = time.process_time()
        poller.start()
        n = int(a.seconds * control_hz)
        for i in range(n):
            t_start = c.initPeriod()
            vz = 0.01 * math.sin(2 * math.pi * 0.5 * i / control_hz)
            t1 = time.perf_counter()
            ok = c.speedL([0.0, 0.0, vz, 0.0, 0.0, 0.0], 1.0, 0.0)
            call.append(time.perf_counter() - t1)
            failures += not ok
            c.waitPeriod(t_start)
        stop.set()
        poller.join()
        if raw is not None:
            raw_thread.join(timeout=1.0)
            raw.close()
        wall = time.monotonic() - wall0
        cpu = mock.cpu_time() - cpu0
        own = time.process_time() - own0
        delays = command_delays(c, r, a.latency) if a.latency else []
        c.speedStop(2.0)
        c.stopScript()
        c.disconnect()
        r.disconnect()
        t0 = mock.t0
        st = mock.status()
        speedl_count = st["speedl_count"]
        print(f"mock ticks late > 1 period: {st['late_ticks']}, worst lateness "
              f"{st['max_late'] * 1e3:.2f} ms")

    seen = seen[1:]  # the first is the state at start
    stamps = [ts for _, ts in seen]
    ages = [now - (t0 + ts) for now, ts in seen]
    period = 1.0 / rate
    expected = round((stamps[-1] - stamps[0]) / period) + 1 if stamps else 0
    gaps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    missing = sum(max(0, round(g / period) - 1) for g in gaps)
    print(f"mock {cfg.robot.profile} at {rate:g} Hz, {wall:.1f} s, speedL loop {control_hz:g} Hz")
    print(f"packets seen {len(stamps)} / expected {expected} "
          f"({100.0 * len(stamps) / max(1, expected):.2f} %), timestamp steps skipped "
          f"{missing}, max step {max(gaps) * 1e3 if gaps else math.nan:.1f} ms")
    print(f"  per second: {len(stamps) / wall:.1f} seen vs {rate:g} expected")
    if raw_stamps:
        rs = raw_stamps[int(0.2 * rate):]  # from about when the loop started
        rexp = round((rs[-1] - rs[0]) / period) + 1
        rgaps = [b - a for a, b in zip(rs, rs[1:], strict=False)]
        print(f"raw socket client: {len(rs)} / {rexp} data packages "
              f"({100.0 * len(rs) / max(1, rexp):.2f} %), timestamp steps > 1 period: "
              f"{sum(g > 1.5 * period for g in rgaps)}")
    print(f"state age at client: p50 {pct(ages, 50) * 1e3:.2f} ms, p99 {pct(ages, 99) * 1e3:.2f}"
          f" ms, max {max(ages) * 1e3:.2f} ms (poll period {a.poll_us:g} us included)")
    print(f"speedL call: p50 {pct(call, 50) * 1e6:.0f} us, p99 {pct(call, 99) * 1e6:.0f} us, "
          f"max {max(call) * 1e6:.0f} us, failures {failures}, mock counted {speedl_count}")
    print(f"mock CPU: {cpu:.2f} s over {wall:.1f} s = {100.0 * cpu / wall:.1f} % of one core")
    print(f"client process CPU: {100.0 * own / wall:.1f} % of one core")
    if delays:
        print(f"command delay (speedL return -> state with the new target), {len(delays)} "
              f"steps: p50 {pct(delays, 50) * 1e3:.2f} ms, p90 {pct(delays, 90) * 1e3:.2f} ms, "
              f"max {max(delays) * 1e3:.2f} ms = p50 {pct(delays, 50) * rate:.2f} / max "
              f"{max(delays) * rate:.2f} periods")
    return 0


def command_delays(c, r, n: int, timeout: float = 0.5) -> list[float]:
    """Seconds from each ``speedL`` step's return to the first received state whose
    ``target_TCP_speed`` shows it; steps at random phases of the controller cycle."""
    rng = random.Random(3)
    out: list[float] = []
    for i in range(n):
        vz = 0.004 if i % 2 == 0 else -0.004
        time.sleep(rng.uniform(0.01, 0.02))  # a random phase within the cycle
        if not c.speedL([0.0, 0.0, vz, 0.0, 0.0, 0.0], 5.0, 0.0):
            continue
        t_sent = time.monotonic()
        deadline = t_sent + timeout
        while time.monotonic() < deadline:
            if r.getTargetTCPSpeed()[2] * vz > 0:
                out.append(time.monotonic() - t_sent)
                break
            time.sleep(0.0001)
    return out


if __name__ == "__main__":
    raise SystemExit(main())
