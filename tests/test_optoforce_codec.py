"""Codec and streaming-parser tests for the OptoForce USB DAQ and RDT protocols."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.worlds.optoforce.codec import (
    DATA_HEADER,
    FRAME_LEN,
    RDT_CMD_BIAS,
    RDT_CMD_START,
    RDT_RECORD_LEN,
    SERIAL_QUERY,
    RdtSequenceTracker,
    UsbFrameParser,
    checksum16,
    decode_config_command,
    decode_rdt_record,
    decode_rdt_records,
    decode_rdt_request,
    decode_usb_frame,
    encode_config_command,
    encode_config_reply,
    encode_rdt_record,
    encode_rdt_request,
    encode_serial_query,
    encode_serial_reply,
    encode_usb_frame,
    inner_header_offset,
    overload_axes,
    rate_to_speed,
    speed_to_rate,
)

SENS = (33.7, 35.6, 4.05, 587.0, 566.0, 868.0)

int16 = st.integers(-32768, 32767)
counts6 = st.tuples(int16, int16, int16, int16, int16, int16)


def frames(n: int, start: int = 0, step: int = 1, counts=(1, 2, 3, 4, 5, 6)) -> list[bytes]:
    return [encode_usb_frame((start + i * step) & 0xFFFF, 0, counts) for i in range(n)]


# ----------------------------------------------------------------- configuration command


def test_config_command_doc_vectors():
    assert encode_config_command(100, 4, False) == bytes.fromhex("AA0032030A040000ED")
    assert encode_config_command(1000, 1, True) == bytes.fromhex("AA0032030101FF01E0")


@pytest.mark.parametrize(
    "rate,speed", [(1000, 1), (333, 3), (333.3, 3), (100, 10), (30, 33), (10, 100)]
)
def test_rate_speed_codes(rate, speed):
    assert rate_to_speed(rate) == speed
    assert speed_to_rate(speed) == pytest.approx(1000 / speed)


@pytest.mark.parametrize("rate", [0, -1, math.nan, math.inf, 2, 5000])
def test_bad_rates_rejected(rate):
    with pytest.raises(ValueError):
        rate_to_speed(rate)


@given(st.integers(1, 255), st.integers(0, 6), st.booleans())
def test_config_command_round_trip(speed, filt, zero):
    cmd = encode_config_command(1000 / speed, filt, zero)
    assert len(cmd) == 9
    cfg = decode_config_command(cmd)
    assert (cfg.speed, cfg.filter_code, cfg.zero) == (speed, filt, 0xFF if zero else 0)
    assert int.from_bytes(cmd[7:], "big") == checksum16(cmd[:7])


def test_config_command_errors():
    cmd = bytearray(encode_config_command(100, 4, False))
    cmd[8] ^= 1
    with pytest.raises(ValueError):
        decode_config_command(bytes(cmd))
    with pytest.raises(ValueError):
        encode_config_command(100, 7, False)
    with pytest.raises(ValueError):
        encode_config_command(100, 4, 3)
    assert encode_config_command(None, 0, False)[4] == 0  # stop


def test_serial_query_bytes():
    assert encode_serial_query() == bytes.fromhex("AB00120800C5") == SERIAL_QUERY
    assert checksum16(SERIAL_QUERY[:4]) == 0xC5


# ----------------------------------------------------------------- data frames


@given(st.integers(0, 0xFFFF), st.integers(0, 0xFFFF), counts6)
def test_frame_round_trip(counter, status, counts):
    raw = encode_usb_frame(counter, status, counts)
    assert len(raw) == FRAME_LEN and raw[:4] == DATA_HEADER
    assert int.from_bytes(raw[20:], "big") == sum(raw[:20])
    f = decode_usb_frame(raw, SENS)
    assert (f.counter, f.status, f.counts) == (counter, status, counts)
    assert f.wrench == pytest.approx([c / s for c, s in zip(counts, SENS, strict=True)])
    assert f.valid == (status == 0)


def test_frame_layout_big_endian():
    raw = encode_usb_frame(0x0102, 0, (337, -356, 405, 587, -566, 868))
    assert raw[4:6] == b"\x01\x02" and raw[6:8] == b"\x00\x00"
    assert struct.unpack(">6h", raw[8:20]) == (337, -356, 405, 587, -566, 868)
    f = decode_usb_frame(raw, SENS)
    assert f.wrench == pytest.approx((10.0, -10.0, 100.0, 1.0, -1.0, 1.0))


def test_counts_saturate_in_encoder():
    f = decode_usb_frame(encode_usb_frame(0, 0, (10**6, -(10**6), 0, 0, 0, 0)), SENS)
    assert f.counts[:2] == (32767, -32768)


@pytest.mark.parametrize(
    "sens",
    [
        None,
        (),
        (1, 2, 3, 4, 5),
        (1, 2, 3, 4, 5, 6, 7),
        (1, 1, 1, 1, 1, 0),
        (1, 1, -1, 1, 1, 1),
        (1, 1, 1, math.nan, 1, 1),
        (1, 1, 1, math.inf, 1, 1),
        ("a",) * 6,
    ],
)
def test_sensitivities_required(sens):
    with pytest.raises(ValueError):
        UsbFrameParser(sens)
    with pytest.raises(ValueError):
        decode_usb_frame(encode_usb_frame(0, 0, (0,) * 6), sens)


def test_status_flags_invalid():
    p = UsbFrameParser(SENS)
    out = p.feed(encode_usb_frame(0, 0x0200, (1,) * 6) + encode_usb_frame(1, 0, (1,) * 6))
    assert [f.valid for f in out] == [False, True]
    assert p.invalid == 1
    assert overload_axes(0x0200) == (True, False, False, False, False, False)
    assert overload_axes(0x0010) == (False,) * 5 + (True,)
    assert overload_axes(0x03F0) == (True,) * 6


# ----------------------------------------------------------------- streaming parser


def _stream() -> tuple[bytes, list[bytes]]:
    fr = frames(6, start=65533)
    data = (
        b"\x00\xaa\x07"  # garbage incl. a partial header
        + encode_config_reply(0)
        + fr[0]
        + encode_serial_reply("UCE0A123")
        + b"".join(fr[1:4])
        + b"\xaa\x07\x08\x10\x01"  # truncated fake frame
        + b"".join(fr[4:])
    )
    return data, fr


def test_parser_whole_stream():
    data, fr = _stream()
    p = UsbFrameParser(SENS, counter_step=1)
    out = p.feed(data)
    assert [f.counter for f in out] == [65533, 65534, 65535, 0, 1, 2]
    assert p.serial_number == "UCE0A123"
    assert p.last_config_result == 0
    assert p.frames == 6 and p.counter_gaps == 0 and p.lost == 0
    assert p.garbage_bytes == 3 + 5
    assert p.bad_checksum >= 1  # the fake frame


def test_parser_split_at_every_offset():
    data, _ = _stream()
    ref = UsbFrameParser(SENS).feed(data)
    for k in range(len(data) + 1):
        p = UsbFrameParser(SENS)
        out = p.feed(data[:k]) + p.feed(data[k:])
        assert out == ref, k
        assert p.serial_number == "UCE0A123"
    p = UsbFrameParser(SENS)
    out = [f for b in data for f in p.feed(bytes([b]))]
    assert out == ref


def test_serial_reply_without_checksum():
    p = UsbFrameParser(SENS)
    out = p.feed(encode_serial_reply("ABCD1234", with_checksum=False) + b"".join(frames(2)))
    assert p.serial_number == "ABCD1234" and len(out) == 2


def test_bad_checksum_counted_and_gap_seen():
    fr = [bytearray(f) for f in frames(5)]
    fr[2][10] ^= 0x40  # corrupt a data byte
    p = UsbFrameParser(SENS, counter_step=1)
    out = p.feed(b"".join(fr))
    assert [f.counter for f in out] == [0, 1, 3, 4]
    assert p.bad_checksum == 1
    assert p.counter_gaps == 1 and p.lost == 1


def test_counter_gaps_repeats_and_wrap():
    p = UsbFrameParser(SENS, counter_step=1)
    seq = [65534, 65535, 0, 1, 1, 4, 5]
    p.feed(b"".join(encode_usb_frame(c, 0, (0,) * 6) for c in seq))
    assert p.repeats == 1
    assert p.counter_gaps == 1 and p.lost == 2


def test_counter_step_learnt_for_1khz_counter():
    p = UsbFrameParser(SENS)  # 100 Hz output, counter at 1 kHz: step 10
    seq = [65520, 65530, 4, 14, 34, 44]
    p.feed(b"".join(encode_usb_frame(c, 0, (0,) * 6) for c in seq))
    assert p.counter_step == 10
    assert p.counter_gaps == 1 and p.lost == 1


def test_config_reply_resets_counter_tracking():
    p = UsbFrameParser(SENS)
    p.feed(b"".join(frames(3, step=10)))
    p.feed(encode_config_reply(0) + b"".join(frames(3, start=500, step=1)))
    assert p.counter_gaps == 0 and p.counter_step == 1


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300), st.lists(st.integers(1, 50), max_size=8))
def test_random_bytes_never_raise(data, cuts):
    p = UsbFrameParser(SENS)
    pos = 0
    for c in cuts:
        p.feed(data[pos : pos + c])
        pos += c
    p.feed(data[pos:])
    # every byte is accounted for: a decoded frame, a rejected candidate or skipped garbage
    assert p.frames * 22 <= len(data)
    assert p.garbage_bytes <= len(data)


@settings(max_examples=200, deadline=None)
@given(
    st.binary(max_size=200),
    st.lists(counts6, min_size=3, max_size=6),
    st.integers(0, 0xFFFF),
    st.integers(1, 23),
)
def test_resync_within_one_frame(garbage, counts_list, start, chunk):
    good = [encode_usb_frame((start + i) & 0xFFFF, 0, c) for i, c in enumerate(counts_list)]
    data = garbage + b"".join(good)
    p = UsbFrameParser(SENS)
    out = []
    for i in range(0, len(data), chunk):
        out += p.feed(data[i : i + chunk])
    out += p.flush()  # the stream ended (a last frame ending in AA 07 08 waits for a byte)
    expected = [(start + i) & 0xFFFF for i in range(len(good))]
    got = [f.counter for f in out]
    # at most the first good frame may be swallowed by a fake header in the garbage
    assert got[-(len(good) - 1) :] == expected[1:]
    assert [f.counts for f in out[-(len(good) - 1) :]] == counts_list[1:]


def test_inner_header_offsets():
    f = encode_usb_frame(7, 0, (1, 2, 3, 4, 5, 6))
    assert inner_header_offset(f) is None
    for q in range(4, 19):  # the whole header inside the window
        w = bytearray(f)
        w[q : q + 4] = DATA_HEADER
        assert inner_header_offset(w) == q
    w = bytearray(f)
    w[19:22] = DATA_HEADER[:3]
    assert inner_header_offset(w) == 19
    w[19:22] = b"\xaa\x07\x09"
    assert inner_header_offset(w) is None
    w = bytearray(f)
    w[20:22] = DATA_HEADER[:2]  # a cut by 2: only the checksum field is borrowed
    assert inner_header_offset(w) is None


def test_a_genuine_frame_holding_the_header_is_dropped_and_counted():
    """The defence's cost: counts 0xAA07, 0x0810 put AA 07 08 10 inside a genuine frame; it is
    dropped (a counter gap) and the stream goes on."""
    odd = encode_usb_frame(1, 0, (-22009, 2064, 0, 0, 0, 0))
    p = UsbFrameParser(SENS, counter_step=1)
    out = p.feed(encode_usb_frame(0, 0, (0,) * 6) + odd + encode_usb_frame(2, 0, (0,) * 6))
    assert [f.counter for f in out] == [0, 2]
    assert p.truncated == 1 and p.counter_gaps == 1 and p.lost == 1


def test_a_frame_ending_in_aa_07_08_waits_for_the_next_byte():
    """Counts whose bytes sum to 0x0708 with Tz's low byte 0xAA end the frame in AA 07 08: the
    byte after it tells a frame cut by 3 bytes (the next header's 0x10) from a frame (the next
    one's AA); ``flush`` releases it when the stream pauses."""
    odd = encode_usb_frame(0, 0, (-1, -1, -102, 0, 0, 170))
    assert odd[19:] == b"\xaa\x07\x08"
    nxt = encode_usb_frame(1, 0, (0,) * 6)
    p = UsbFrameParser(SENS, counter_step=1)
    assert p.feed(odd) == []  # held
    assert [f.counter for f in p.feed(nxt)] == [0, 1]
    p = UsbFrameParser(SENS, counter_step=1)
    assert p.feed(odd) == [] and [f.counter for f in p.flush()] == [0]
    assert p.flush() == [] and p.truncated == 0
    p = UsbFrameParser(SENS, counter_step=1)
    assert p.feed(odd + b"\x10") == []  # AA 07 08 10: the next header began at offset 19
    assert p.truncated == 1 and len(p._buf) == 4


# ----------------------------------------------------------------- RDT


def test_rdt_request_codec():
    assert encode_rdt_request(RDT_CMD_START, 0) == bytes.fromhex("1234000200000000")
    assert encode_rdt_request(RDT_CMD_BIAS, 0xFF) == bytes.fromhex("12340042000000FF")
    assert decode_rdt_request(encode_rdt_request(0x82, 10)) == (0x82, 10)
    with pytest.raises(ValueError):
        decode_rdt_request(b"\x12\x35" + bytes(6))
    with pytest.raises(ValueError):
        decode_rdt_request(bytes(7))
    with pytest.raises(ValueError):
        encode_rdt_request(0x10000, 0)


def test_rdt_record_scaling():
    raw = encode_rdt_record(7, 99, 0, (12345, -20000, 2_000_000, 12345, -100000, 1))
    assert len(raw) == RDT_RECORD_LEN
    r = decode_rdt_record(raw)
    assert (r.sequence, r.counter, r.status, r.valid) == (7, 99, 0, True)
    assert r.wrench == pytest.approx((1.2345, -2.0, 200.0, 0.12345, -1.0, 1e-5))
    assert not decode_rdt_record(encode_rdt_record(1, 1, 4, (0,) * 6)).valid
    assert r.to_sample(1.5).counter == 7


@given(
    st.integers(0, 2**32 - 1),
    st.integers(0, 2**32 - 1),
    st.integers(0, 2**32 - 1),
    st.tuples(*[st.integers(-(2**31), 2**31 - 1)] * 6),
)
def test_rdt_record_round_trip(seq, counter, status, values):
    r = decode_rdt_record(encode_rdt_record(seq, counter, status, values))
    assert (r.sequence, r.counter, r.status, r.values) == (seq, counter, status, values)


def test_rdt_multi_record_datagram():
    d = encode_rdt_record(1, 1, 0, (0,) * 6) + encode_rdt_record(2, 2, 0, (0,) * 6)
    assert [r.sequence for r in decode_rdt_records(d)] == [1, 2]
    for bad in (b"", d[:-1], d + b"\x00"):
        with pytest.raises(ValueError):
            decode_rdt_records(bad)


def test_rdt_tracker_loss_reorder_duplicate():
    t = RdtSequenceTracker()
    verdicts = [t.update(s) for s in (1, 2, 3, 6, 5, 6, 7)]
    assert verdicts == ["first", "ok", "ok", "gap", "late", "duplicate", "ok"]
    assert (t.lost, t.gaps, t.reordered, t.duplicates) == (2, 1, 1, 1)


def test_rdt_tracker_wrap_and_restart():
    t = RdtSequenceTracker(window=100)
    for s in (2**32 - 2, 2**32 - 1, 0, 1):
        t.update(s)
    assert t.lost == 0 and t.reordered == 0
    assert t.update(4) == "gap" and t.lost == 2
    t2 = RdtSequenceTracker(window=100)
    t2.update(2**32 - 1)
    assert t2.update(2) == "gap" and t2.lost == 2
    assert t2.update(2**32 - 1) == "late"
    assert t2.update(2**31 + 100) == "restart" and t2.restarts == 1
    t2.reset()
    assert t2.update(5) == "first" and t2.lost == 0


def test_rdt_tracker_early_restart_run():
    t = RdtSequenceTracker(window=1024, restart_run=4)
    for s in range(1, 501):
        t.update(s)
    verdicts = [t.update(s) for s in range(1, 7)]
    assert verdicts == ["late", "late", "late", "restart", "ok", "ok"]
    assert t.reordered == 0 and t.restarts == 1 and t.lost == 0


@given(
    st.integers(0, 2**32 - 1),
    st.lists(st.booleans(), min_size=2, max_size=200),
)
def test_rdt_tracker_counts_drops(start, keep):
    keep[0] = keep[-1] = True
    t = RdtSequenceTracker()
    for i, k in enumerate(keep):
        if k:
            t.update((start + i) & 0xFFFFFFFF)
    assert t.lost == keep.count(False)
    assert t.reordered == 0 and t.restarts == 0
