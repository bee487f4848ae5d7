"""Fuzzed sensor streams: what ``test_optoforce_codec.py`` does not cover.

USB (``UsbFrameParser``): valid frames interleaved with garbage, corrupted and truncated frames
and counter jumps, fed in random chunks: never an exception, every intact frame decoded
(except at most the one right after a bad segment), no sample with wrong bytes from a
truncated frame that the next frame's header follows, bad checksums and counter gaps counted
exactly as a reference computes them from the frames decoded.

UDP (``UdpRdtDriver``, the real receive thread against a fake sensor box on loopback): random
datagrams, truncated and oversized records, random sequence numbers: the thread survives,
malformed datagrams and invalid records are counted, and the first valid record after the
garbage is the driver's latest sample.
"""

from __future__ import annotations

import socket
import threading
import time

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from semiactive.worlds.optoforce.codec import (
    DATA_HEADER,
    FRAME_LEN,
    RDT_CMD_START,
    RDT_RECORD_LEN,
    RdtSequenceTracker,
    UsbFrameParser,
    checksum16,
    decode_rdt_request,
    decode_usb_frame,
    encode_rdt_record,
    encode_usb_frame,
    inner_header_offset,
)
from semiactive.worlds.optoforce.driver import UdpRdtDriver

SENS = (33.7, 35.6, 4.05, 587.0, 566.0, 868.0)
BOX_HOST = "127.0.1.211"
int16 = st.integers(-32768, 32767)
counts6 = st.tuples(*[int16] * 6)
#: cuts (bytes lost from a frame's end, header and counter kept) that can pass the checksum
#: when the next frame's head completes them (``_cut_that_passes``)
PASSING_CUTS = [3, 4, *range(6, FRAME_LEN - 5)]

# ---------------------------------------------------------------- USB


def _cut_that_passes(counter: int, ca, cb, t: int) -> tuple[bytes, bytes] | None:
    """A frame cut by its last ``t`` bytes and the intact frame after it, made so that the cut
    frame's 22-byte window (its 22 - t bytes and the next frame's first t) passes the 16-bit
    checksum; None when no such cut exists. t <= 5: the window's checksum field holds the next
    header's 07 08, 08 10 or 10 xx, and the cut frame's count bytes are set to reach it (for
    t = 5 they cannot: the window's 20 bytes sum to at most 3701 < 0x1000); t >= 6: the next
    frame carries the window's sum there (its counter, status or counts), with its own
    checksum redone."""
    a = bytearray(encode_usb_frame(counter, 0, ca))
    b = bytearray(encode_usb_frame((counter + 1) & 0xFFFF, 0, cb))
    keep = FRAME_LEN - t
    if t <= 5:
        target = int.from_bytes((a[:keep] + b[:t])[20:22], "big")
        adjustable = range(8, min(keep, 20))
        for i in adjustable:
            a[i] = 0
        need = target - checksum16((a[:keep] + b[:t])[:20])
        if not 0 <= need <= 255 * len(adjustable):
            return None
        for i in adjustable:
            a[i] = min(255, need)
            need -= a[i]
    else:
        b[t - 2 : t] = checksum16((a[:keep] + b[:t])[:20]).to_bytes(2, "big")
        b[20:22] = checksum16(b[:20]).to_bytes(2, "big")
    window = a[:keep] + b[:t]
    assert checksum16(window[:20]) == int.from_bytes(window[20:22], "big")
    return bytes(a[:keep]), bytes(b)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 0xFFFF), counts6, counts6, counts6,
       st.sampled_from(PASSING_CUTS), st.integers(1, 30))
def test_a_cut_frame_that_passes_the_checksum_is_rejected(counter, ca, cb, cc, t, chunk):
    """The framing weakness itself: a frame that lost its last t >= 3 bytes (header and
    counter intact) is completed by the next frame's head and passes the additive checksum;
    the parser rejects it (``truncated``) and decodes the next frame, whatever the chunking."""
    made = _cut_that_passes(counter, ca, cb, t)
    assert made is not None
    cut, nxt = made
    before = encode_usb_frame((counter - 1) & 0xFFFF, 0, cc)
    after = encode_usb_frame((counter + 2) & 0xFFFF, 0, cc)
    assume(all(inner_header_offset(f) is None for f in (before, nxt, after)))  # genuine frames
    data = before + cut + nxt + after
    p = UsbFrameParser(SENS)
    out = []
    for i in range(0, len(data), chunk):
        out += p.feed(data[i : i + chunk])
    want = [decode_usb_frame(f, SENS) for f in (before, nxt, after)]
    assert out == want
    assert p.truncated == 1 and p.bad_checksum == 0
    assert p.garbage_bytes == len(cut)


def test_a_cut_by_five_bytes_cannot_pass():
    assert _cut_that_passes(0, (0,) * 6, (0,) * 6, 5) is None
    assert _cut_that_passes(0xFFFF, (-1,) * 6, (-1,) * 6, 5) is None


@st.composite
def usb_stream(draw):
    """Segments (kind, bytes, frame): "ok" an intact frame (``frame`` is its bytes), "bad"
    anything else (garbage, a corrupted frame, or a truncated one whose whole ``frame`` was
    cut; ``frame`` None for garbage and for a cut made to pass the checksum, which an intact
    frame follows)."""
    segs = []
    counter = draw(st.integers(0, 0xFFFF))
    for _ in range(draw(st.integers(1, 25))):
        kind = draw(st.sampled_from(["ok", "ok", "ok", "jump", "garbage", "corrupt",
                                     "truncated", "status", "passing-cut"]))
        if kind == "passing-cut":  # the weakness: a cut frame the next frame's head completes
            made = _cut_that_passes(counter, draw(counts6), draw(counts6),
                                    draw(st.sampled_from(PASSING_CUTS)))
            assert made is not None
            cut, nxt = made
            segs += [("bad", cut, None), ("ok", nxt, nxt)]
            counter = int.from_bytes(nxt[4:6], "big")
            continue
        if kind == "jump":
            counter = (counter + draw(st.integers(2, 0xFFFF))) & 0xFFFF
            kind = "ok"
        else:
            counter = (counter + 1) & 0xFFFF
        frame = encode_usb_frame(counter, 0, draw(counts6))
        if kind == "ok":
            segs.append(("ok", frame, frame))
        elif kind == "status":  # a valid frame with an error status: decoded, flagged invalid
            frame = encode_usb_frame(counter, draw(st.integers(1, 0xFFFF)), draw(counts6))
            segs.append(("ok", frame, frame))
        elif kind == "garbage":
            segs.append(("bad", draw(st.binary(min_size=1, max_size=60)), None))
        elif kind == "corrupt":  # flip bits in the body or the checksum (header intact)
            i = draw(st.integers(4, FRAME_LEN - 1))
            b = bytearray(frame)
            b[i] ^= draw(st.integers(1, 255))
            segs.append(("bad", bytes(b), frame))
        else:
            segs.append(("bad", frame[: draw(st.integers(1, FRAME_LEN - 1))], frame))
    return segs


def _holds_a_header(frame: bytes) -> bool:
    """An intact frame whose own bytes 4-21 hold AA 07 08 10 at offset 4-18 or AA 07 08 at
    19: the parser takes it for a truncated frame and drops it (``UsbFrameParser``)."""
    q = frame.find(DATA_HEADER, 4)
    return 0 <= q <= 18 or frame[19:22] == DATA_HEADER[:3]


def _explained(got, segs, data) -> bool:
    """Whether the decoded frames ``got`` are the stream's intact frames in order, where an
    intact frame may be missing only right after a bad segment (or when it holds a header
    itself), and a frame from a bad segment may appear only as the defence allows: a frame
    cut by t >= 3 bytes (header and counter intact) only when the 4 bytes right after the cut
    are not a data header; cut by 1 or 2 bytes, only with its own data (bytes 0-19 intact:
    its counter, status and counts)."""
    starts, o = [], 0
    for _, b, _ in segs:
        starts.append(o)
        o += len(b)

    def from_bad(k: int, f) -> bool:
        _, b, frame = segs[k]
        if len(b) == FRAME_LEN or len(b) < 6 or b[:4] != DATA_HEADER:
            return False  # a corrupted frame (its checksum fails), no header or counter
        if f.counter != int.from_bytes(b[4:6], "big"):
            return False
        t = FRAME_LEN - len(b)
        if t <= 2:
            return frame is not None and f == decode_usb_frame(frame, SENS)
        return data[starts[k] + len(b):starts[k] + len(b) + 4] != DATA_HEADER

    reach = {0}  # frames of got explained by the segments so far
    for k, (kind, _, frame) in enumerate(segs):
        nxt = set()
        for i in reach:
            if kind == "ok":
                if i < len(got) and got[i] == decode_usb_frame(frame, SENS):
                    nxt.add(i + 1)
                if (k > 0 and segs[k - 1][0] == "bad") or _holds_a_header(frame):
                    nxt.add(i)
            else:
                nxt.add(i)
                if i < len(got) and from_bad(k, got[i]):
                    nxt.add(i + 1)
        reach = nxt
    return len(got) in reach


def _reference_gaps(counters: list[int]) -> tuple[int, int, int]:
    gaps = lost = repeats = 0
    for a, b in zip(counters, counters[1:]):
        d = (b - a) & 0xFFFF
        if d == 0:
            repeats += 1
        elif d != 1:
            gaps += 1
            if d < 0x8000:
                lost += d - 1
    return gaps, lost, repeats


@settings(max_examples=300, deadline=None)
@given(usb_stream(), st.lists(st.integers(1, 64), min_size=1, max_size=20))
def test_usb_interleaved_faults(segs, chunks):
    data = b"".join(s[1] for s in segs)
    p = UsbFrameParser(SENS, counter_step=1)
    out = []
    pos, i = 0, 0
    while pos < len(data):
        n = chunks[i % len(chunks)]
        out += p.feed(data[pos:pos + n])  # never raises
        pos += n
        i += 1
    out += p.flush()  # the stream ended: a frame ending in AA 07 08 waited for the next byte
    # every intact frame comes out, except at most the first one after a bad segment; a frame
    # from a bad segment only where the 16-bit additive checksum cannot tell and the parser's
    # defence does not reach: a truncated frame completed by bytes that are not a frame header
    # (it would reject one the next header follows), or one cut by 1-2 bytes, whose data are
    # its own (``_explained``)
    assert _explained(out, segs, data), ([f.counter for f in out], segs)
    # the books: a bad checksum per corrupted frame at least, gaps as the reference says
    corrupted = sum(1 for s in segs if s[0] == "bad" and len(s[1]) == FRAME_LEN
                    and s[1][:4] == DATA_HEADER)
    got = [f.counter for f in out]
    assert p.bad_checksum >= corrupted
    assert p.frames == len(out)
    assert p.invalid == sum(1 for f in out if f.status != 0)
    assert (p.counter_gaps, p.lost, p.repeats) == _reference_gaps(got)
    assert p.garbage_bytes <= len(data) - FRAME_LEN * len(out)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=400), counts6, st.integers(0, 0xFFFF), st.integers(1, 30))
def test_usb_resync_after_garbage_mid_stream(garbage, counts, start, chunk):
    """Garbage between two runs of good frames: the second run is back within one frame."""
    run1 = [encode_usb_frame((start + i) & 0xFFFF, 0, counts) for i in range(3)]
    run2 = [encode_usb_frame((start + 10 + i) & 0xFFFF, 0, counts) for i in range(3)]
    data = b"".join(run1) + garbage + b"".join(run2)
    p = UsbFrameParser(SENS)
    out = []
    for i in range(0, len(data), chunk):
        out += p.feed(data[i:i + chunk])
    out += p.flush()  # the stream ended (a last frame ending in AA 07 08 waits for a byte)
    got = [f.counter for f in out]
    assert got[:3] == [(start + i) & 0xFFFF for i in range(3)]
    assert got[-2:] == [(start + 11) & 0xFFFF, (start + 12) & 0xFFFF]
    assert len(p._buf) <= FRAME_LEN  # bounded buffering whatever came in


# ---------------------------------------------------------------- UDP (RDT)


class FakeBox(threading.Thread):
    """Answers START with one valid record (seq 1), then relays what the test sends."""

    def __init__(self, host: str) -> None:
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.peer = None
        self.halt = threading.Event()

    def run(self) -> None:
        while not self.halt.is_set():
            try:
                data, addr = self.sock.recvfrom(100)
            except (TimeoutError, OSError):
                continue
            try:
                cmd, _ = decode_rdt_request(data)
            except ValueError:
                continue
            if cmd == RDT_CMD_START:
                self.peer = addr
                self.sock.sendto(encode_rdt_record(1, 1, 0, (0,) * 6), addr)

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.peer)

    def close(self) -> None:
        self.halt.set()
        self.join(1.0)
        self.sock.close()


values6 = st.tuples(*[st.integers(-(2**31), 2**31 - 1)] * 6)
datagram = st.one_of(
    st.binary(max_size=200).filter(lambda b: len(b) % RDT_RECORD_LEN),          # bad length
    st.binary(min_size=RDT_RECORD_LEN, max_size=RDT_RECORD_LEN),                 # random record
    st.builds(lambda r, k: r[:k], st.builds(encode_rdt_record, st.integers(0, 2**32 - 1),
                                            st.integers(0, 2**32 - 1), st.integers(0, 3),
                                            values6),
              st.integers(1, RDT_RECORD_LEN - 1)),                                # truncated
    st.builds(lambda r, extra: r + extra, st.builds(encode_rdt_record, st.integers(0, 2**32 - 1),
                                                    st.just(0), st.just(0), values6),
              st.binary(min_size=1, max_size=35)),                                # oversized
    st.lists(st.builds(encode_rdt_record, st.integers(0, 2**32 - 1), st.just(0),
                       st.integers(0, 2), values6), min_size=1, max_size=4)
    .map(b"".join),                                                               # jumps
)


@pytest.mark.wire
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(datagram, max_size=15), values6)
def test_udp_driver_survives_random_datagrams(grams, final_values):
    box = FakeBox(BOX_HOST)
    box.start()
    drv = UdpRdtDriver(BOX_HOST, box.port, rate_hz=None, command_delay=0.0,
                       retry_interval=0.3, recv_timeout=0.02)
    try:
        drv.open()
        for g in grams:
            box.send(g)
        # valid data resumes: the record right after the newest the tracker accepted
        ref = RdtSequenceTracker()
        ref.update(1)
        for g in grams:
            if g and len(g) % RDT_RECORD_LEN == 0:
                for i in range(0, len(g), RDT_RECORD_LEN):
                    ref.update(int.from_bytes(g[i:i + 4], "big"))
        resume = (ref.last + 1) & 0xFFFFFFFF
        box.send(encode_rdt_record(resume, 0, 0, final_values))
        records = 1 + sum(len(g) // RDT_RECORD_LEN for g in grams
                          if g and len(g) % RDT_RECORD_LEN == 0) + 1
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:  # resume may equal 1, the record of the START
            s = drv.latest()
            if s is not None and s.counter == resume and drv.stats()["frames"] == records:
                break
            time.sleep(0.002)
        s = drv.latest()
        assert s is not None and s.counter == resume, (s, resume)
        assert s.valid
        assert drv.is_open() and drv._thread is not None and drv._thread.is_alive()
        st_ = drv.stats()
        bad_len = sum(1 for g in grams if not g or len(g) % RDT_RECORD_LEN)
        assert st_["malformed"] == bad_len
        assert st_["frames"] == records
        assert st_["errors"] == 0 and st_["last_error"] is None
        invalid = sum(1 for g in grams if g and len(g) % RDT_RECORD_LEN == 0
                      for i in range(0, len(g), RDT_RECORD_LEN)
                      if int.from_bytes(g[i + 8:i + 12], "big") != 0)
        assert st_["invalid"] == invalid
    finally:
        drv.close()
        box.close()
