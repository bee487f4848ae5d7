"""Mock OnRobot Ethernet DAQ / Compute Box: a UDP server speaking RDT."""

from __future__ import annotations

import select
import socket
import time
from collections.abc import Sequence

from semiactive.mock.optoforce.chain import MockBase, Pacer, SignalChain, Source, resolve_errors
from semiactive.models.sensor import FILTER_CUTOFF_HZ, SensorErrors
from semiactive.worlds.optoforce.codec import (
    MAX_SPEED,
    RDT_CMD_BIAS,
    RDT_CMD_SET_FILTER,
    RDT_CMD_SET_SPEED,
    RDT_CMD_START,
    RDT_CMD_STOP,
    RDT_PORT,
    TARE,
    UNTARE,
    decode_rdt_request,
    encode_rdt_record,
    speed_to_rate,
    wrench_to_rdt_values,
)


class MockRdtSensor(MockBase):
    """UDP server speaking the RDT protocol on ``(host, port)`` (``port=0``: ephemeral,
    read ``.port`` after ``start()``).

    Commands: stop, start (data = sample count, 0 = endless; records go to the
    requester's address; the RDT sequence restarts at 1 when a stopped stream starts),
    bias (0xFF tare to the current value, 0x00 remove), filter (code 0-6), speed
    (data = 1000 / rate_hz). Anything else is ignored and counted in ``malformed``.
    ``errors`` (or just ``noise_std`` [N]) and ``direction`` (the contact axis in the sensor
    frame): see :class:`~semiactive.mock.optoforce.chain.SignalChain`. A dropped sample
    still takes its sequence number (the loss shows as a gap).
    """

    _thread_name = "mock-optoforce-rdt"

    def __init__(
        self,
        host: str,
        source: Source,
        port: int = RDT_PORT,
        rate_hz: float = 1000.0,
        noise_std: float | None = None,
        seed: int | None = None,
        *,
        errors: SensorErrors | None = None,
        direction: Sequence[float] = (0.0, 0.0, 1.0),
    ) -> None:
        super().__init__()
        self.host = host
        self._req_port = int(port)
        self.port = int(port)
        self._chain = SignalChain(source, resolve_errors(noise_std, errors), seed, direction)
        self._pacer = Pacer(rate_hz)
        self.rate_hz = float(rate_hz)
        self._sock: socket.socket | None = None
        self._target: tuple[str, int] | None = None
        self._remaining = 0  # samples left, 0 = endless
        self.sequence = 0
        self.counter = 0
        self.commands: list[tuple[int, int]] = []

    @property
    def filter_code(self) -> int:
        return self._chain.filter_code

    @property
    def streaming(self) -> bool:
        return self._target is not None

    @property
    def biased(self) -> bool:
        """Whether a device tare is in force."""
        return bool(self._chain.tare.any())

    def start(self) -> None:
        if self._thread is not None:
            return
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.host, self._req_port))
        except OSError:
            sock.close()
            raise
        sock.setblocking(False)
        self._sock = sock
        self.port = sock.getsockname()[1]
        self._spawn()

    def stop(self) -> None:
        self._join()
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()
        self._target = None

    def _external_bias(self) -> None:
        self._chain.do_tare(1.0 / self.rate_hz)

    def _handle(self, data: bytes, addr: tuple[str, int]) -> None:
        try:
            command, value = decode_rdt_request(data)
        except ValueError:  # wrong length or header
            self.malformed += 1
            return
        if command == RDT_CMD_STOP:
            self._target = None
        elif command == RDT_CMD_START:
            if self._target is None:
                self.sequence = 0
                self._pacer.set_rate(self.rate_hz)
            self._target = addr
            self._remaining = value
        elif command == RDT_CMD_BIAS:
            if value == TARE:
                self._chain.do_tare(1.0 / self.rate_hz)
            elif value == UNTARE:
                self._chain.clear_tare()
            else:
                self.malformed += 1
                return
        elif command == RDT_CMD_SET_FILTER:
            if value not in FILTER_CUTOFF_HZ:
                self.malformed += 1
                return
            self._chain.filter_code = value
        elif command == RDT_CMD_SET_SPEED:
            if not 1 <= value <= MAX_SPEED:
                self.malformed += 1
                return
            self.rate_hz = speed_to_rate(value)
            self._pacer.set_rate(self.rate_hz)
        else:
            self.malformed += 1
            return
        self.commands.append((command, value))

    def _emit(self, sock: socket.socket) -> None:
        self.counter = (self.counter + 1) & 0xFFFFFFFF
        if self._target is None:
            return
        y, bits = self._chain.output(1.0 / self.rate_hz, self.overload)
        self.samples_generated += 1
        self.sequence = (self.sequence + 1) & 0xFFFFFFFF
        values = wrench_to_rdt_values(y)
        if self._chain.dropped():
            self.samples_dropped += 1
        elif not self.stall:
            try:
                sock.sendto(
                    encode_rdt_record(self.sequence, self.counter, bits, values), self._target
                )
                self.samples_sent += 1
            except OSError:
                pass
        if self._remaining:
            self._remaining -= 1
            if self._remaining == 0:
                self._target = None

    def _run(self) -> None:
        sock = self._sock
        assert sock is not None
        stop = self._stop
        pacer = self._pacer
        while not stop.is_set():
            now = time.monotonic()
            ready, _, _ = select.select([sock], [], [], pacer.timeout(now))
            if ready:
                for _ in range(64):
                    try:
                        data, addr = sock.recvfrom(2048)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        break  # e.g. ICMP error from an old client
                    self._handle(data, addr)
            self._apply_injected()
            for _ in range(pacer.due(time.monotonic())):
                self._emit(sock)
