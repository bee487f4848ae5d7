"""USB DAQ codec (CDC serial, 1 Mbaud): 22-byte big-endian data frames with header
``AA 07 08 10``, uint16 sample counter, uint16 status, six int16 counts and a uint16 checksum
(sum of bytes 0-19); the 9-byte configuration command, its 7-byte reply, and the
serial-number query/reply. Pure; no I/O."""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

from semiactive.worlds.optoforce.common import (
    TARE,
    UNTARE,
    ForceSample,
    _check_filter,
    checksum16,
    rate_to_speed,
    speed_to_rate,
    validate_sensitivities,
)

BAUDRATE = 1_000_000
DATA_HEADER = b"\xaa\x07\x08\x10"
FRAME_LEN = 22
CONFIG_HEADER = b"\xaa\x00\x32\x03"
CONFIG_LEN = 9
CONFIG_REPLY_HEADER = b"\xaa\x00\x50\x01"
CONFIG_REPLY_LEN = 7
SERIAL_QUERY = b"\xab\x00\x12\x08\x00\xc5"
SERIAL_REPLY_HEADER = b"\xaa\x00\x12\x08"
SERIAL_LEN = 8
#: Serial reply with its uint16 checksum (the doc lists only the 12 bytes without it;
#: the parser accepts both forms).
SERIAL_REPLY_LEN = 4 + SERIAL_LEN + 2

_FRAME = struct.Struct(">4sHH6hH")
_COUNTS = struct.Struct(">6h")


@dataclass(frozen=True)
class UsbConfig:
    """Decoded configuration command."""

    speed: int  # 1000 / rate_Hz, 0 = stop
    filter_code: int
    zero: int  # 255 = tare now, 0 = unzero

    @property
    def rate_hz(self) -> float:
        return speed_to_rate(self.speed)


def encode_config_command(rate_hz: float | None, filter_code: int, zero: bool | int) -> bytes:
    """9-byte ``AA 00 32 03 SPEED FILTER ZERO CHK_H CHK_L``.

    ``rate_hz=None`` (or 0) encodes SPEED 0 (stop).  ``zero`` True/255 tares, False/0
    removes the zero.
    """
    speed = 0 if not rate_hz else rate_to_speed(rate_hz)
    _check_filter(filter_code)
    if isinstance(zero, bool):
        zero_byte = TARE if zero else UNTARE
    elif zero in (UNTARE, TARE):
        zero_byte = int(zero)
    else:
        raise ValueError(f"zero must be a bool, 0 or 255, got {zero!r}")
    body = CONFIG_HEADER + bytes((speed, filter_code, zero_byte))
    return body + struct.pack(">H", checksum16(body))


def decode_config_command(data: bytes) -> UsbConfig:
    """Inverse of :func:`encode_config_command`; ``ValueError`` on a bad command."""
    data = bytes(data)
    if len(data) != CONFIG_LEN or data[:4] != CONFIG_HEADER:
        raise ValueError("not a configuration command")
    if struct.unpack(">H", data[7:9])[0] != checksum16(data[:7]):
        raise ValueError("configuration command checksum mismatch")
    return UsbConfig(speed=data[4], filter_code=data[5], zero=data[6])


def encode_serial_query() -> bytes:
    """The 6-byte serial-number query ``AB 00 12 08 00 C5``."""
    return SERIAL_QUERY


def encode_config_reply(result: int = 0) -> bytes:
    """7-byte configuration reply ``AA 00 50 01 <result> <chk16>``."""
    body = CONFIG_REPLY_HEADER + bytes((result & 0xFF,))
    return body + struct.pack(">H", checksum16(body))


def encode_serial_reply(serial: str, with_checksum: bool = True) -> bytes:
    """Serial reply ``AA 00 12 08`` + 8 ASCII bytes (+ uint16 checksum)."""
    raw = serial.encode("ascii")
    if len(raw) != SERIAL_LEN:
        raise ValueError(f"serial number must be {SERIAL_LEN} ASCII characters, got {serial!r}")
    body = SERIAL_REPLY_HEADER + raw
    return body + struct.pack(">H", checksum16(body)) if with_checksum else body


def encode_usb_frame(counter: int, status: int, counts: Sequence[int]) -> bytes:
    """22-byte data frame (counts are clipped to int16, counter/status masked)."""
    clipped = [max(-32768, min(32767, int(c))) for c in counts]
    if len(clipped) != 6:
        raise ValueError("need 6 counts")
    body = (
        DATA_HEADER + struct.pack(">HH", counter & 0xFFFF, status & 0xFFFF) + _COUNTS.pack(*clipped)
    )
    return body + struct.pack(">H", checksum16(body))


@dataclass(frozen=True)
class UsbFrame:
    """One checksum-verified USB data frame."""

    counter: int
    status: int
    counts: tuple[int, int, int, int, int, int]
    wrench: tuple[float, float, float, float, float, float]  # N, N m (sensor frame)
    valid: bool  # status == 0 and finite

    def to_sample(self, t_host: float, t_arrival: float | None = None) -> ForceSample:
        """The sample read at ``t_host`` [s] (host monotonic), arrived at ``t_arrival``
        (default: ``t_host``, a read time)."""
        return ForceSample(t_host, self.wrench, self.valid, self.counter,
                           t_host if t_arrival is None else t_arrival)


def _counts_to_wrench(counts: Sequence[int], sens: Sequence[float]) -> tuple[float, ...]:
    return tuple(c / s for c, s in zip(counts, sens, strict=True))


def wrench_to_counts(wrench: Sequence[float], sensitivities: Sequence[float]) -> list[int]:
    """Raw counts of a wrench [N x3, N m x3] at ``sensitivities`` [counts/N x3, counts/N m
    x3], rounded (the inverse of the decoder's counts / sensitivity; not clipped)."""
    return [round(v * k) for v, k in zip(wrench, sensitivities, strict=True)]


def decode_usb_frame(data: bytes, sensitivities: Sequence[float]) -> UsbFrame:
    """Decode one 22-byte frame; ``ValueError`` on bad header/length/checksum."""
    sens = validate_sensitivities(sensitivities)
    data = bytes(data)
    if len(data) != FRAME_LEN or data[:4] != DATA_HEADER:
        raise ValueError("not a data frame")
    return _decode_frame_unchecked(data, 0, sens, verify=True)


#: first offset inside a frame window at which ``UsbFrameParser`` looks for the next frame's
#: header (a truncation that kept the header leaves at least 4 bytes)
_INNER_FIRST = len(DATA_HEADER)
#: last such offset: the header's first 3 bytes still fit in the window there; a cut by 1 or 2
#: bytes puts the next header on the checksum field only (the data bytes 0-19 are intact)
_INNER_LAST = FRAME_LEN - 3


def inner_header_offset(window: bytes | bytearray | memoryview) -> int | None:
    """Where a data-frame header starts inside a 22-byte window, if anywhere it matters.

    The offset q in ``_INNER_FIRST``..``_INNER_LAST`` (4..19) of the first place where the
    window holds ``DATA_HEADER``, or for q = 19 its first three bytes, AA 07 08 (its fourth
    is the byte after the window, which ``UsbFrameParser`` checks); None if there is none.
    That is where a frame cut to q bytes (its header intact) puts the next frame's header.
    """
    w = bytes(window[:FRAME_LEN])
    q = w.find(DATA_HEADER, _INNER_FIRST)
    if 0 <= q <= _INNER_LAST:
        return q
    if w[_INNER_LAST:FRAME_LEN] == DATA_HEADER[: FRAME_LEN - _INNER_LAST]:
        return _INNER_LAST
    return None


def _decode_frame_unchecked(
    buf: bytes | bytearray, pos: int, sens: tuple[float, ...], verify: bool
) -> UsbFrame:
    _hdr, counter, status, fx, fy, fz, tx, ty, tz, chk = _FRAME.unpack_from(buf, pos)
    if verify and chk != checksum16(memoryview(buf)[pos : pos + FRAME_LEN - 2]):
        raise ValueError("data frame checksum mismatch")
    counts = (fx, fy, fz, tx, ty, tz)
    wrench = _counts_to_wrench(counts, sens)
    valid = status == 0 and all(math.isfinite(w) for w in wrench)
    return UsbFrame(counter, status, counts, wrench, valid)  # type: ignore[arg-type]


class UsbFrameParser:
    """Streaming parser for the DAQ-to-host byte stream.

    ``feed(chunk)`` accepts arbitrary chunks and returns the complete, checksum-verified
    data frames found so far.  Configuration replies and serial-number replies are
    consumed (``last_config_result``, ``serial_number``); anything else is skipped byte
    by byte until the next header (resynchronisation), so a corrupted or fake header
    costs at most the frame it overlaps.

    Truncated frames: the checksum is a 16-bit sum, so a frame that lost its last t bytes on
    the line (header and counter intact) and is completed by the next t bytes of the stream
    passes it by chance (about 1 in 65536, found by the fuzz test); its counter is intact and
    in sequence, so counter continuity cannot tell either, and holding every frame until the
    next one arrived would add a sample period of latency. Defence (cheap, no added latency
    but in a rare case below): a checksum-valid window whose bytes 4-21 hold the data header
    AA 07 08 10 at offset 4-18, or AA 07 08 at offset 19 with 10 as the byte after the window
    (``inner_header_offset``), is rejected (``truncated``) and parsing resumes at that header.
    A cut by t bytes puts the next frame's header at offset 22 - t, so every cut by t >= 3
    that the next frame's header follows is rejected, whatever that frame holds. A cut by 1
    or 2 bytes puts it on the checksum field only: the data bytes 0-19 are the frame's own,
    so a window that passes is the right sample (the next frame's header is consumed and
    that frame lost). Not caught: a cut completed by bytes that do not start with a data
    header (line noise, a header itself damaged), which passes by checksum chance alone.
    Costs: a window ending in AA 07 08 (a count's low byte 0xAA and a checksum of 0x0708) is
    held until the next byte arrives (normally the next frame's AA, one sample period later;
    ``flush`` releases it when the stream pauses); the driver stamps it with the read that
    released it. A genuine frame whose own bytes hold AA 07 08 10 at offset 4-18 is dropped
    (counted in ``truncated``, seen as a counter gap): at an even offset that takes a
    non-zero status or the counts 0xAA07 = -22009 then 0x0810 = 2064, at an odd one a count
    of exactly 0x0708 = 1800 between a byte 0xAA and a byte 0x10 (the neighbouring counts'
    or the checksum's): an isolated coincidence, not a steady state.

    Counter tracking: the counter step between consecutive frames is ``counter_step``
    if given, otherwise learnt as the smallest forward difference seen (the counter may
    count output frames or run at a fixed 1 kHz).  A difference of 0 counts as a
    repeat; any other difference than the step as a gap, with ``lost`` estimated as
    ``round(diff / step) - 1``.  Tracking restarts after a configuration reply.
    """

    _MAX_LOOKAHEAD = FRAME_LEN  # longest message we ever need buffered

    def __init__(self, sensitivities: Sequence[float], counter_step: int | None = None) -> None:
        self._sens = validate_sensitivities(sensitivities)
        if counter_step is not None and not 1 <= counter_step <= 0x7FFF:
            raise ValueError("counter_step must be in 1..32767")
        self._fixed_step = counter_step
        self._step = counter_step
        self._buf = bytearray()
        self._last_counter: int | None = None
        self._in_sync = True
        self.serial_number: str | None = None
        self.last_config_result: int | None = None
        self.frames = 0
        self.bad_checksum = 0
        self.counter_gaps = 0
        self.lost = 0
        self.repeats = 0
        self.invalid = 0
        self.garbage_bytes = 0
        self.resyncs = 0
        self.config_replies = 0
        self.serial_replies = 0
        self.truncated = 0  # checksum-valid windows with a data header inside (class docstring)

    @property
    def sensitivities(self) -> tuple[float, ...]:
        return self._sens

    @property
    def counter_step(self) -> int | None:
        """Step currently assumed between consecutive counters (None = not learnt yet)."""
        return self._step

    def reset_counter(self) -> None:
        """Forget the last counter (and a learnt step), e.g. after reconfiguration."""
        self._last_counter = None
        self._step = self._fixed_step

    def stats(self) -> dict[str, int]:
        return {
            "frames": self.frames,
            "bad_checksum": self.bad_checksum,
            "counter_gaps": self.counter_gaps,
            "lost": self.lost,
            "repeats": self.repeats,
            "invalid": self.invalid,
            "garbage_bytes": self.garbage_bytes,
            "resyncs": self.resyncs,
            "config_replies": self.config_replies,
            "serial_replies": self.serial_replies,
            "truncated": self.truncated,
        }

    # ------------------------------------------------------------------ internals
    def _skip(self, n: int) -> None:
        if n <= 0:
            return
        if self._in_sync:
            self.resyncs += 1
            self._in_sync = False
        self.garbage_bytes += n

    def _track_counter(self, counter: int) -> None:
        last = self._last_counter
        self._last_counter = counter
        if last is None:
            return
        diff = (counter - last) & 0xFFFF
        if diff == 0:
            self.repeats += 1
            return
        if self._fixed_step is None and diff < 0x8000:
            if self._step is None or diff < self._step:
                self._step = diff  # learnt (a smaller) step; not a gap
                return
        step = self._step
        if step is None or diff == step:
            return
        self.counter_gaps += 1
        if diff < 0x8000:
            self.lost += max(0, round(diff / step) - 1)

    def feed(self, data: bytes | bytearray | memoryview) -> list[UsbFrame]:
        """Add a chunk of the stream; return the frames it completed (oldest first)."""
        self._buf.extend(data)
        return self._parse(final=False)

    def flush(self) -> list[UsbFrame]:
        """The stream paused (or ended): release a frame held for the byte after it (a frame
        ending in AA 07 08, class docstring). Bytes of an incomplete message stay buffered."""
        return self._parse(final=True)

    def _parse(self, final: bool) -> list[UsbFrame]:
        buf = self._buf
        out: list[UsbFrame] = []
        pos = 0
        n = len(buf)
        while True:
            start = buf.find(0xAA, pos)
            if start < 0:
                self._skip(n - pos)
                pos = n
                break
            self._skip(start - pos)
            pos = start
            if n - pos < 4:
                break  # need the rest of a header
            head = bytes(buf[pos : pos + 4])
            if head == DATA_HEADER:
                if n - pos < FRAME_LEN:
                    break
                chk = (buf[pos + 20] << 8) | buf[pos + 21]
                if chk != checksum16(memoryview(buf)[pos : pos + 20]):
                    self.bad_checksum += 1
                    self._skip(1)
                    pos += 1
                    continue
                inner = inner_header_offset(buf[pos : pos + FRAME_LEN])
                if inner == _INNER_LAST:  # AA 07 08 at the end: the byte after decides
                    if n - pos == FRAME_LEN and not final:
                        break  # held for one byte (a frame follows within a sample period)
                    if n - pos == FRAME_LEN or buf[pos + FRAME_LEN] != DATA_HEADER[3]:
                        inner = None  # no header follows: the frame's own bytes
                if inner is not None:  # a truncated frame completed by the next one's header
                    self.truncated += 1
                    self._skip(inner)
                    pos += inner
                    continue
                frame = _decode_frame_unchecked(buf, pos, self._sens, verify=False)
                pos += FRAME_LEN
                self._in_sync = True
                self.frames += 1
                if not frame.valid:
                    self.invalid += 1
                self._track_counter(frame.counter)
                out.append(frame)
            elif head == CONFIG_REPLY_HEADER:
                if n - pos < CONFIG_REPLY_LEN:
                    break
                chk = (buf[pos + 5] << 8) | buf[pos + 6]
                if chk != checksum16(memoryview(buf)[pos : pos + 5]):
                    self._skip(1)
                    pos += 1
                    continue
                self.last_config_result = buf[pos + 4]
                self.config_replies += 1
                self.reset_counter()
                pos += CONFIG_REPLY_LEN
                self._in_sync = True
            elif head == SERIAL_REPLY_HEADER:
                if n - pos < SERIAL_REPLY_LEN:
                    break
                raw = bytes(buf[pos + 4 : pos + 12])
                chk = (buf[pos + 12] << 8) | buf[pos + 13]
                if chk == checksum16(memoryview(buf)[pos : pos + 12]):
                    length = SERIAL_REPLY_LEN
                elif all(0x20 <= b < 0x7F for b in raw):
                    length = SERIAL_REPLY_LEN - 2  # reply without checksum
                else:
                    self._skip(1)
                    pos += 1
                    continue
                self.serial_number = raw.decode("ascii", errors="replace").strip("\x00 ")
                self.serial_replies += 1
                pos += length
                self._in_sync = True
            else:
                self._skip(1)
                pos += 1
        del buf[:pos]
        if len(buf) > self._MAX_LOOKAHEAD:  # cannot happen, but never grow unbounded
            self._skip(len(buf) - self._MAX_LOOKAHEAD)
            del buf[: len(buf) - self._MAX_LOOKAHEAD]
        return out
