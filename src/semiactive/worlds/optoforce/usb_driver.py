"""The OptoForce USB DAQ driver (CDC serial at 1 Mbaud)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import serial

from semiactive.worlds.optoforce.common import (
    FILTER_CUTOFF_HZ,
    _check_filter,
    rate_to_speed,
    speed_to_rate,
    validate_sensitivities,
)
from semiactive.worlds.optoforce.driver_base import ThreadedDriver
from semiactive.worlds.optoforce.usb_codec import (
    BAUDRATE,
    UsbFrameParser,
    encode_config_command,
    encode_serial_query,
)

_STAT_KEYS = ("frames", "bad_checksum", "counter_gaps", "lost", "reordered", "invalid")


class UsbDaqDriver(ThreadedDriver):
    """OptoForce USB DAQ on a (CDC) serial port at 1 Mbaud.

    ``sensitivities``: counts per N (Fx, Fy, Fz) and counts per N m (Tx, Ty, Tz) from
    the sensor's sensitivity report; required.  ``rate_hz`` is the DAQ output rate
    (SPEED = round(1000 / rate_hz)); ``filter_code`` 0-6 (see ``FILTER_CUTOFF_HZ``);
    ``zero`` sends ZERO=255 (device tare) instead of 0 (no zero).  ``counter_step``
    fixes the expected counter increment per frame (None = learn it).
    """

    _thread_name = "optoforce-usb"

    def __init__(
        self,
        port: str,
        sensitivities: Sequence[float],
        rate_hz: float = 1000.0,
        filter_code: int = 2,
        zero: bool = False,
        *,
        counter_step: int | None = None,
        open_timeout: float = 2.0,
        read_timeout: float = 0.05,
    ) -> None:
        super().__init__(open_timeout)
        self.port = port
        self._sens = validate_sensitivities(sensitivities)
        self._speed = rate_to_speed(rate_hz)
        self.filter_code = _check_filter(filter_code)
        self.zero = bool(zero)
        self._counter_step = counter_step
        self.read_timeout = float(read_timeout)
        self._serial: Any = None
        self._parser = UsbFrameParser(self._sens, counter_step)

    def open(self) -> None:
        if self._thread is not None:
            return
        self._parser = UsbFrameParser(self._sens, self._counter_step)
        self._reset_queue()
        self._error = None
        ser = serial.serial_for_url(
            self.port,
            baudrate=BAUDRATE,
            bytesize=serial.EIGHTBITS,
            parity=serial.PARITY_NONE,
            stopbits=serial.STOPBITS_ONE,
            timeout=self.read_timeout,
            write_timeout=1.0,
        )
        self._serial = ser
        try:
            ser.reset_input_buffer()
            ser.write(encode_serial_query())
            ser.write(
                encode_config_command(speed_to_rate(self._speed), self.filter_code, self.zero)
            )
            ser.flush()
            self._start_thread()
            if not self._first.wait(self.open_timeout):
                raise TimeoutError(f"no data frame from OptoForce DAQ on {self.port}")
            deadline = time.monotonic() + 0.2  # the serial reply normally precedes data
            while self._parser.serial_number is None and time.monotonic() < deadline:
                time.sleep(0.005)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        self._join_thread()
        ser, self._serial = self._serial, None
        if ser is not None:
            try:
                ser.close()
            except Exception:  # pragma: no cover - best effort
                pass

    def _run(self) -> None:
        ser = self._serial
        parser = self._parser
        stop = self._stop
        while not stop.is_set():
            try:
                data = ser.read(1)
                if data:
                    waiting = ser.in_waiting
                    if waiting:
                        data += ser.read(waiting)
            except (serial.SerialException, OSError) as exc:
                if stop.is_set():
                    break
                self._error = f"{type(exc).__name__}: {exc}"
                self._errors += 1
                stop.wait(0.05)
                continue
            t_host = time.monotonic()  # no kernel stamp on a tty: the read time
            with self._lock:
                # an idle read (read_timeout without a byte) releases a frame the parser
                # holds for the byte after it (UsbFrameParser: truncated frames)
                frames = parser.feed(data) if data else parser.flush()
            for frame in frames:
                self._publish(frame.to_sample(t_host))

    def stats(self) -> dict:
        with self._lock:
            s = self._parser.stats()
        s["reordered"] = 0
        s["errors"] = self._errors
        s["last_error"] = self._error
        return {**{k: s[k] for k in _STAT_KEYS}, **s}

    def serial_number(self) -> str | None:
        return self._parser.serial_number

    def reported_configuration(self) -> dict:
        """What the DAQ itself has told us: its reply to our configuration (0 = accepted),
        how many replies came, its serial number and the output rate it delivers."""
        with self._lock:
            result, replies = self._parser.last_config_result, self._parser.config_replies
            step = self._parser.counter_step
        return {"config_result": result, "config_replies": replies,
                "serial_number": self._parser.serial_number, "counter_step": step,
                "rate_hz_measured": self.measured_rate()}

    def configuration_changed(self) -> str | None:
        """A reason when the DAQ's configuration is no longer the one set at open: a
        configuration reply we did not ask for (someone reconfigured it), a refused
        configuration, or an output rate outside the configured one's band."""
        with self._lock:
            result, replies = self._parser.last_config_result, self._parser.config_replies
        if replies > 1:
            return f"sensor answered {replies} configuration commands; we sent one"
        if result not in (None, 0):
            return f"sensor refused the configuration (result {result})"
        return self._rate_changed(speed_to_rate(self._speed))

    def settings(self) -> dict:
        return {
            "interface": "usb-daq",
            "port": self.port,
            "baudrate": BAUDRATE,
            "rate_hz": speed_to_rate(self._speed),
            "speed_code": self._speed,
            "filter_code": self.filter_code,
            "filter_cutoff_hz": FILTER_CUTOFF_HZ[self.filter_code],
            "device_zero": self.zero,
            "sensitivities": list(self._sens),
            "counter_step": self._parser.counter_step,
            "config_result": self._parser.last_config_result,
            "serial_number": self._parser.serial_number,
        }
