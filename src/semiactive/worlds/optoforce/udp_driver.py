"""The OnRobot Ethernet DAQ / Compute Box driver (ATI Net F/T style RDT over UDP)."""

from __future__ import annotations

import math
import os
import socket
import struct
import sys
import time

from semiactive.worlds.optoforce.common import (
    FILTER_CUTOFF_HZ,
    TARE,
    UNTARE,
    ForceSample,
    _check_filter,
    rate_to_speed,
    speed_to_rate,
)
from semiactive.worlds.optoforce.driver_base import ThreadedDriver, arrival_from_stamp
from semiactive.worlds.optoforce.rdt_codec import (
    RDT_CMD_BIAS,
    RDT_CMD_SET_FILTER,
    RDT_CMD_SET_SPEED,
    RDT_CMD_START,
    RDT_CMD_STOP,
    RDT_FORCE_SCALE,
    RDT_PORT,
    RDT_RECORD_LEN,
    RDT_TORQUE_SCALE,
    RdtSequenceTracker,
    decode_rdt_records,
    encode_rdt_request,
)

_LINUX = sys.platform.startswith("linux")
#: SOL_SOCKET option (and control-message type) of nanosecond receive stamps; 35 on Linux
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
_TIMESPEC = struct.Struct("@qq")  # struct timespec on 64-bit Linux: tv_sec, tv_nsec
_ANC_SPACE = socket.CMSG_SPACE(_TIMESPEC.size)


class UdpRdtDriver(ThreadedDriver):
    """OnRobot Ethernet DAQ / Compute Box (ATI Net F/T style RDT over UDP).

    On ``open`` it sends speed, filter, bias (0xFF if ``bias`` else 0x00) and start
    (endless), waiting ``command_delay`` after each, and re-sends start up to
    ``start_retries`` times until a record arrives; ``TimeoutError`` if none does.
    ``close`` sends stop.  ``rate_hz=None`` leaves the speed untouched; the counter in
    the samples is the RDT sequence number.

    Arrival: each datagram is stamped by the kernel (``SO_TIMESTAMPNS``, read with
    ``recvmsg``) and the stamp converted to host monotonic time
    (:func:`~semiactive.worlds.optoforce.driver_base.arrival_from_stamp`); where the option
    is missing or a stamp is implausible the read time is used (counted in
    ``stamp_fallbacks``; ``settings()["arrival_stamp"]`` says which).
    """

    _thread_name = "optoforce-rdt"

    def __init__(
        self,
        host: str,
        port: int = RDT_PORT,
        rate_hz: float | None = 1000.0,
        filter_code: int = 2,
        bias: bool = False,
        *,
        command_delay: float = 0.005,
        start_retries: int = 3,
        retry_interval: float = 0.25,
        recv_timeout: float = 0.05,
    ) -> None:
        super().__init__(open_timeout=start_retries * retry_interval)
        self.host = host
        self.port = int(port)
        self._speed = None if rate_hz is None else rate_to_speed(rate_hz)
        self.filter_code = _check_filter(filter_code)
        self.bias = bool(bias)
        self.command_delay = float(command_delay)
        self.start_retries = max(1, int(start_retries))
        self.retry_interval = float(retry_interval)
        self.recv_timeout = float(recv_timeout)
        self._sock: socket.socket | None = None
        self._tracker = RdtSequenceTracker()
        self._frames = 0
        self._invalid = 0
        self._malformed = 0
        self._start_attempts = 0
        self._stamp_fallbacks = 0
        self._restarts_at_open = 0
        self._kernel_stamps = hasattr(socket, "SO_TIMESTAMPNS") or _LINUX

    def _send(self, command: int, data: int = 0) -> None:
        sock = self._sock
        if sock is None:
            return
        try:
            sock.send(encode_rdt_request(command, data))
        except OSError as exc:
            self._error = f"{type(exc).__name__}: {exc}"
            self._errors += 1
        if self.command_delay > 0:
            time.sleep(self.command_delay)

    def open(self) -> None:
        if self._thread is not None:
            return
        self._reset_queue()
        self._error = None
        with self._lock:
            self._tracker = RdtSequenceTracker()
            self._frames = self._invalid = self._malformed = 0
        self._start_attempts = 0
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock = sock
        try:
            sock.settimeout(self.recv_timeout)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            try:
                sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
                self._kernel_stamps = True
            except OSError:
                self._kernel_stamps = False
            sock.connect((self.host, self.port))
            self._start_thread()
            self._send(RDT_CMD_STOP)
            if self._speed is not None:
                self._send(RDT_CMD_SET_SPEED, self._speed)
            self._send(RDT_CMD_SET_FILTER, self.filter_code)
            self._send(RDT_CMD_BIAS, TARE if self.bias else UNTARE)
            for _ in range(self.start_retries):
                with self._lock:
                    self._tracker.reset()
                self._start_attempts += 1
                self._send(RDT_CMD_START, 0)
                if self._first.wait(self.retry_interval):
                    break
            else:
                raise TimeoutError(f"no RDT data from {self.host}:{self.port}")
            with self._lock:
                self._restarts_at_open = self._tracker.restarts
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        if self._sock is not None:
            self._send(RDT_CMD_STOP)
        self._join_thread()
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()
        psock, self._poll_sock = getattr(self, "_poll_sock", None), None
        if psock is not None:
            psock.close()

    def _recv(self, sock: socket.socket, buf: bytearray) -> tuple[int, float, float]:
        """One datagram into ``buf``: (length, read time, arrival time), monotonic [s]."""
        if not self._kernel_stamps:
            n = sock.recv_into(buf)
            t = time.monotonic()
            return n, t, t
        n, anc, _flags, _addr = sock.recvmsg_into([buf], _ANC_SPACE)
        now_rt = time.time_ns()
        t_host = time.monotonic()
        for level, kind, data in anc:
            if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= 16:
                sec, nsec = _TIMESPEC.unpack_from(data)
                t_arr = arrival_from_stamp(sec * 1_000_000_000 + nsec, now_rt, t_host)
                if t_arr is not None:
                    return n, t_host, t_arr
        self._stamp_fallbacks += 1
        return n, t_host, t_host

    def _process(self, data: bytes, t_host: float, t_arr: float) -> None:
        """Decode one datagram and publish its fresh records."""
        try:
            records = decode_rdt_records(data)
        except ValueError:
            with self._lock:
                self._malformed += 1
            return
        fresh = []
        with self._lock:
            for rec in records:
                self._frames += 1
                if not rec.valid:
                    self._invalid += 1
                verdict = self._tracker.update(rec.sequence)
                if verdict not in ("late", "duplicate"):
                    fresh.append(rec)
        for rec in fresh:
            valid = rec.valid and all(math.isfinite(w) for w in rec.wrench)
            self._publish(ForceSample(t_host, rec.wrench, valid, rec.sequence, t_arr))

    def poll(self) -> int:
        """Read every datagram already queued in the kernel, now, in the caller's thread (the
        trial loop, every cycle): after a stall of our own process the newest sample and its
        arrival stamp are then current even if the reader thread has not run yet. Never
        blocks; returns the datagrams read."""
        sock = self._sock
        if sock is None:
            return 0
        if getattr(self, "_poll_sock", None) is None:
            # a second socket object on a duplicate descriptor, non-blocking: a read that
            # finds the queue empty (the reader thread took the datagram) returns at once
            self._poll_sock = socket.socket(fileno=os.dup(sock.fileno()))
            self._poll_sock.setblocking(False)
        psock = self._poll_sock
        buf = bytearray(65536)
        n_read = 0
        while n_read < 256:
            try:
                n, t_host, t_arr = self._recv(psock, buf)
            except (BlockingIOError, InterruptedError, TimeoutError):
                break
            except OSError:
                break  # the reader thread reports socket errors
            self._process(bytes(buf[:n]), t_host, t_arr)
            n_read += 1
        return n_read

    def _run(self) -> None:
        sock = self._sock
        assert sock is not None
        stop = self._stop
        buf = bytearray(65536)
        view = memoryview(buf)
        while not stop.is_set():
            try:
                n, t_host, t_arr = self._recv(sock, buf)
            except TimeoutError:
                continue
            except OSError as exc:  # e.g. ICMP port unreachable before the box answers
                if stop.is_set():
                    break
                self._error = f"{type(exc).__name__}: {exc}"
                self._errors += 1
                stop.wait(0.01)
                continue
            self._process(bytes(view[:n]), t_host, t_arr)

    def stats(self) -> dict:
        with self._lock:
            t = self._tracker.stats()
            return {
                "frames": self._frames,
                "bad_checksum": 0,
                "counter_gaps": t["gaps"],
                "lost": t["lost"],
                "reordered": t["reordered"] + t["duplicates"],
                "invalid": self._invalid,
                "malformed": self._malformed,
                "duplicates": t["duplicates"],
                "restarts": t["restarts"],
                "start_attempts": self._start_attempts,
                "stamp_fallbacks": self._stamp_fallbacks,
                "queue_overflow": self._overflow,
                "errors": self._errors,
                "last_error": self._error,
            }

    def serial_number(self) -> str | None:
        return None  # not available over RDT

    def reported_configuration(self) -> dict:
        """What the box tells us over RDT: only its stream (rate, restarts, status). RDT has
        no configuration read-back: filter and bias are as we set them at open, unless
        another host sent commands, which the stream does not reveal (a bias command shows
        only as a force step: :mod:`semiactive.core.sensor_check`)."""
        with self._lock:
            restarts = self._tracker.restarts - self._restarts_at_open
        return {"rate_hz_measured": self.measured_rate(), "stream_restarts": restarts}

    def configuration_changed(self) -> str | None:
        """A reason when the stream shows a reconfiguration since open: a restarted RDT
        sequence (a stop/start from elsewhere) or an output rate outside the configured
        one's band."""
        with self._lock:
            restarts = self._tracker.restarts - self._restarts_at_open
        if restarts > 0:
            return f"RDT stream restarted {restarts} time(s) since it was configured"
        return self._rate_changed(None if self._speed is None else speed_to_rate(self._speed))

    def settings(self) -> dict:
        return {
            "interface": "udp-rdt",
            "host": self.host,
            "port": self.port,
            "rate_hz": None if self._speed is None else speed_to_rate(self._speed),
            "speed_code": self._speed,
            "filter_code": self.filter_code,
            "filter_cutoff_hz": FILTER_CUTOFF_HZ[self.filter_code],
            "device_bias": self.bias,
            "arrival_stamp": "kernel" if self._kernel_stamps else "read-time",
            "force_counts_per_n": RDT_FORCE_SCALE,
            "torque_counts_per_nm": RDT_TORQUE_SCALE,
            "record_len": RDT_RECORD_LEN,
        }
