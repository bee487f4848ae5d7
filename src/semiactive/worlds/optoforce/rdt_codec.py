"""Ethernet DAQ / Compute Box codec: ATI Net F/T style "RDT" over UDP port 49152, 8-byte
``!HHI`` requests and 36-byte ``!IIIiiiiii`` records (force = value / 10000 N, torque =
value / 100000 N m), and the sequence-number bookkeeping. Pure; no I/O."""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

from semiactive.worlds.optoforce.common import ForceSample

RDT_PORT = 49152
RDT_HEADER = 0x1234
RDT_CMD_STOP = 0x0000
RDT_CMD_START = 0x0002
RDT_CMD_BIAS = 0x0042
RDT_CMD_SET_FILTER = 0x0081
RDT_CMD_SET_SPEED = 0x0082
RDT_REQUEST_LEN = 8
RDT_RECORD_LEN = 36
#: counts per N and per N m of the RDT int32 values
RDT_FORCE_SCALE = 10000.0
RDT_TORQUE_SCALE = 100000.0

_RDT_REQ = struct.Struct("!HHI")
_RDT_REC = struct.Struct("!IIIiiiiii")


def encode_rdt_request(command: int, data: int = 0) -> bytes:
    """8-byte ``!HHI`` request (header 0x1234, command, data)."""
    if not 0 <= command <= 0xFFFF or not 0 <= data <= 0xFFFFFFFF:
        raise ValueError("command must be uint16 and data uint32")
    return _RDT_REQ.pack(RDT_HEADER, command, data)


def decode_rdt_request(data: bytes) -> tuple[int, int]:
    """``(command, data)`` of an 8-byte request; ``ValueError`` if malformed."""
    if len(data) != RDT_REQUEST_LEN:
        raise ValueError(f"RDT request must be {RDT_REQUEST_LEN} bytes, got {len(data)}")
    header, command, value = _RDT_REQ.unpack(data)
    if header != RDT_HEADER:
        raise ValueError(f"bad RDT header 0x{header:04x}")
    return command, value


@dataclass(frozen=True)
class RdtRecord:
    """One 36-byte RDT record."""

    sequence: int  # RDT sequence number (per UDP record)
    counter: int  # device sample counter (ft_sequence)
    status: int
    values: tuple[int, int, int, int, int, int]  # raw int32
    wrench: tuple[float, float, float, float, float, float]  # N, N m
    valid: bool  # status == 0 and finite

    def to_sample(self, t_host: float, t_arrival: float | None = None) -> ForceSample:
        """The sample read at ``t_host`` [s] (host monotonic), arrived at ``t_arrival``
        (default: ``t_host``, a read time)."""
        return ForceSample(t_host, self.wrench, self.valid, self.sequence,
                           t_host if t_arrival is None else t_arrival)


def encode_rdt_record(sequence: int, counter: int, status: int, values: Sequence[int]) -> bytes:
    """36-byte record from raw int32 values (clipped to int32)."""
    if len(values) != 6:
        raise ValueError("need 6 values")
    clipped = [max(-(2**31), min(2**31 - 1, int(v))) for v in values]
    return _RDT_REC.pack(sequence & 0xFFFFFFFF, counter & 0xFFFFFFFF, status & 0xFFFFFFFF, *clipped)


def wrench_to_rdt_values(wrench: Sequence[float]) -> list[int]:
    """RDT int32 values of a wrench [N x3, N m x3]: force x ``RDT_FORCE_SCALE``, torque x
    ``RDT_TORQUE_SCALE``, rounded (the inverse of the decoder's scaling; not clipped)."""
    if len(wrench) != 6:
        raise ValueError("need 6 values")
    return [int(round(v * RDT_FORCE_SCALE)) for v in wrench[:3]] + [
        int(round(v * RDT_TORQUE_SCALE)) for v in wrench[3:]
    ]


def _rdt_from_tuple(t: tuple[int, ...]) -> RdtRecord:
    seq, counter, status = t[0], t[1], t[2]
    values = t[3:9]
    wrench = tuple(v / RDT_FORCE_SCALE for v in values[:3]) + tuple(
        v / RDT_TORQUE_SCALE for v in values[3:]
    )
    valid = status == 0 and all(math.isfinite(w) for w in wrench)
    return RdtRecord(seq, counter, status, values, wrench, valid)  # type: ignore[arg-type]


def decode_rdt_record(data: bytes) -> RdtRecord:
    """Decode exactly one 36-byte record; ``ValueError`` otherwise."""
    if len(data) != RDT_RECORD_LEN:
        raise ValueError(f"RDT record must be {RDT_RECORD_LEN} bytes, got {len(data)}")
    return _rdt_from_tuple(_RDT_REC.unpack(data))


def decode_rdt_records(data: bytes) -> list[RdtRecord]:
    """Decode a datagram holding one or more back-to-back records."""
    if not data or len(data) % RDT_RECORD_LEN:
        raise ValueError(f"datagram length {len(data)} is not a multiple of {RDT_RECORD_LEN}")
    return [_rdt_from_tuple(t) for t in _RDT_REC.iter_unpack(data)]


class RdtSequenceTracker:
    """Loss / reordering bookkeeping on uint32 RDT sequence numbers.

    ``update(seq)`` returns one of ``"first"``, ``"ok"``, ``"gap"`` (``lost`` grows by
    the number of skipped numbers), ``"late"`` (an older packet than the newest seen:
    reordered; it was already counted lost and should be discarded by a consumer that
    keeps only the newest sample), ``"duplicate"`` (same as newest) or ``"restart"``
    (a jump back by more than ``window``, or ``restart_run`` consecutive numbers all
    behind the newest: the stream restarted, tracking resyncs).
    """

    def __init__(self, window: int = 1024, restart_run: int = 8) -> None:
        self.window = int(window)
        self.restart_run = max(2, int(restart_run))
        self.reset()

    def reset(self) -> None:
        self.last: int | None = None
        self.received = 0
        self.lost = 0
        self.gaps = 0
        self.reordered = 0
        self.duplicates = 0
        self.restarts = 0
        self._late_last: int | None = None
        self._late_run = 0

    def update(self, seq: int) -> str:
        seq &= 0xFFFFFFFF
        self.received += 1
        last = self.last
        if last is None:
            self.last = seq
            return "first"
        diff = (seq - last) & 0xFFFFFFFF
        if diff == 0:
            self.duplicates += 1
            return "duplicate"
        if diff < 0x80000000 or 0x100000000 - diff > self.window:
            self._late_last = None
            self._late_run = 0
        if diff == 1:
            self.last = seq
            return "ok"
        if diff < 0x80000000:
            self.gaps += 1
            self.lost += diff - 1
            self.last = seq
            return "gap"
        back = 0x100000000 - diff
        if back <= self.window:
            if self._late_last is not None and seq == (self._late_last + 1) & 0xFFFFFFFF:
                self._late_run += 1
            else:
                self._late_run = 1
            self._late_last = seq
            if self._late_run < self.restart_run:
                self.reordered += 1
                return "late"
            # a run of consecutive "late" numbers is a restarted stream, not reordering
            self.reordered -= self._late_run - 1
            self._late_last = None
            self._late_run = 0
        self.restarts += 1
        self.last = seq
        return "restart"

    def stats(self) -> dict[str, int]:
        return {
            "received": self.received,
            "lost": self.lost,
            "gaps": self.gaps,
            "reordered": self.reordered,
            "duplicates": self.duplicates,
            "restarts": self.restarts,
        }
