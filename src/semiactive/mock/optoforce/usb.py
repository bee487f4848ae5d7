"""Mock OptoForce USB DAQ: a pseudo-terminal speaking the DAQ's serial protocol."""

from __future__ import annotations

import os
import select
import time
import tty
from collections.abc import Sequence

from semiactive.mock.optoforce.chain import MockBase, Pacer, SignalChain, Source, resolve_errors
from semiactive.models.sensor import FILTER_CUTOFF_HZ, SensorErrors
from semiactive.worlds.optoforce.codec import (
    CONFIG_HEADER,
    CONFIG_LEN,
    SERIAL_QUERY,
    TARE,
    UNTARE,
    decode_config_command,
    encode_config_reply,
    encode_serial_reply,
    encode_usb_frame,
    speed_to_rate,
    validate_sensitivities,
    wrench_to_counts,
)

#: default mock sensitivities [counts/N x3, counts/N m x3]; 200 N -> 20000 counts
MOCK_USB_SENSITIVITIES = (100.0, 100.0, 100.0, 2000.0, 2000.0, 2000.0)


class MockUsbDaq(MockBase):
    """Pseudo-terminal that behaves like the OptoForce USB DAQ; open ``.port``.

    Streams from ``start()`` at the power-up default (``rate_hz``, 15 Hz filter unless
    ``filter_code`` is given).  Parses the 9-byte configuration command (bad checksum:
    ignored, counted in ``malformed``), answers it with the 7-byte reply and applies
    speed / filter / zero; answers the serial-number query with ``serial`` (8 ASCII
    characters, reply with checksum).  ``counter_step`` is the counter increment per
    frame (``None``: 1 per frame; ``"1kHz"``: the counter runs at 1 kHz, i.e. it
    increments by SPEED per frame).  Writes never block: if the host does not read,
    frames are dropped (``dropped``). ``errors`` (or just ``noise_std`` [N]) and
    ``direction``: see :class:`~semiactive.mock.optoforce.chain.SignalChain`; a sample the
    sensor model drops still advances the counter (``samples_dropped``).
    """

    _thread_name = "mock-optoforce-usb"

    def __init__(
        self,
        source: Source,
        rate_hz: float = 100.0,
        noise_std: float | None = None,
        seed: int | None = None,
        sensitivities: Sequence[float] = MOCK_USB_SENSITIVITIES,
        *,
        filter_code: int = 4,
        serial: str = "HEXSIM01",
        counter_step: int | str | None = None,
        errors: SensorErrors | None = None,
        direction: Sequence[float] = (0.0, 0.0, 1.0),
    ) -> None:
        super().__init__()
        self.sensitivities = validate_sensitivities(sensitivities)
        self._chain = SignalChain(source, resolve_errors(noise_std, errors), seed, direction,
                                  int(filter_code))
        self.rate_hz = float(rate_hz)
        self._pacer = Pacer(rate_hz)
        self.serial = serial
        encode_serial_reply(serial)  # validate
        self.counter_step = counter_step
        self.counter = 0
        self.dropped = 0
        self.configs: list[tuple[int, int, int]] = []
        self._master: int | None = None
        self._slave: int | None = None
        self.port: str | None = None
        self._rx = bytearray()
        self._out = bytearray()  # pending replies

    @property
    def filter_code(self) -> int:
        return self._chain.filter_code

    def start(self) -> None:
        if self._thread is not None:
            return
        master, slave = os.openpty()
        tty.setraw(master)
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self.port = os.ttyname(slave)
        self._spawn()

    def stop(self) -> None:
        self._join()
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None

    def _step(self) -> int:
        if self.counter_step == "1kHz":
            return max(1, round(1000.0 / self.rate_hz)) if self.rate_hz > 0 else 1
        return int(self.counter_step or 1)

    def _parse_rx(self) -> None:
        buf = self._rx
        while buf:
            i_cfg = buf.find(CONFIG_HEADER)
            i_ser = buf.find(SERIAL_QUERY)
            cands = [i for i in (i_cfg, i_ser) if i >= 0]
            if not cands:
                keep = len(SERIAL_QUERY) - 1  # a command may be split across reads
                if len(buf) > keep:
                    self.malformed += 1
                    del buf[: len(buf) - keep]
                return
            i = min(cands)
            if i > 0:
                self.malformed += 1
                del buf[:i]
            if buf.startswith(SERIAL_QUERY):
                del buf[: len(SERIAL_QUERY)]
                self._out += encode_serial_reply(self.serial)
                continue
            if len(buf) < CONFIG_LEN:
                return
            try:
                cfg = decode_config_command(bytes(buf[:CONFIG_LEN]))
            except ValueError:  # bad checksum (the header matched)
                self.malformed += 1
                del buf[:1]
                continue
            del buf[:CONFIG_LEN]
            self._apply_config(cfg.speed, cfg.filter_code, cfg.zero)

    def _apply_config(self, speed: int, filt: int, zero: int) -> None:
        result = 0
        if filt in FILTER_CUTOFF_HZ:
            self._chain.filter_code = filt
        else:
            result = 1
        self.rate_hz = speed_to_rate(speed)
        self._pacer.set_rate(self.rate_hz)
        if zero == TARE:
            self._chain.do_tare(1.0 / self.rate_hz if self.rate_hz > 0 else 0.01)
        elif zero == UNTARE:
            self._chain.clear_tare()
        self.configs.append((speed, filt, zero))
        self._out += encode_config_reply(result)

    def _external_bias(self) -> None:
        self._chain.do_tare(1.0 / self.rate_hz if self.rate_hz > 0 else 0.01)

    def _frame(self) -> bytes:
        y, bits = self._chain.output(1.0 / self.rate_hz, self.overload)
        counts = wrench_to_counts(y, self.sensitivities)
        frame = encode_usb_frame(self.counter, bits, counts)
        self.counter = (self.counter + self._step()) & 0xFFFF
        self.samples_generated += 1
        if self._chain.dropped():
            self.samples_dropped += 1
            return b""
        return frame

    def _write(self, fd: int, data: bytes) -> bool:
        try:
            n = os.write(fd, data)
        except (BlockingIOError, InterruptedError):
            self.dropped += 1
            return False
        except OSError:
            self.dropped += 1
            return False
        return n == len(data)

    def _run(self) -> None:
        master = self._master
        assert master is not None
        stop = self._stop
        pacer = self._pacer
        while not stop.is_set():
            now = time.monotonic()
            ready, _, _ = select.select([master], [], [], pacer.timeout(now))
            if ready:
                try:
                    data = os.read(master, 4096)
                except (BlockingIOError, InterruptedError):
                    data = b""
                except OSError:
                    data = b""
                    stop.wait(0.01)
                if data:
                    self._rx += data
                    self._parse_rx()
            if self._out and not self.stall:
                out, self._out = bytes(self._out), bytearray()
                self._write(master, out)
            self._apply_injected()
            n = pacer.due(time.monotonic())
            if n:
                frames = [f for f in (self._frame() for _ in range(n)) if f]
                if frames and not self.stall and self._write(master, b"".join(frames)):
                    self.samples_sent += len(frames)
