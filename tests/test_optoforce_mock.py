"""Drivers against the mock sensors over real UDP (127.0.0.61) and a real pty."""

from __future__ import annotations

import os
import socket
import threading
import time

import pytest

from semiactive.mock.optoforce import MOCK_USB_SENSITIVITIES, MockRdtSensor, MockUsbDaq
from semiactive.worlds.optoforce.codec import (
    RDT_CMD_START,
    RDT_CMD_STOP,
    ForceSample,
    decode_rdt_records,
    encode_rdt_request,
)
from semiactive.worlds.optoforce.driver import ForceSensorDriver, UdpRdtDriver, UsbDaqDriver

pytestmark = pytest.mark.wire


HOST = "127.0.0.61"
NOISE = 0.05
TRUE = [3.0, -4.0, 25.0, 0.2, -0.1, 0.05]


class Source:
    def __init__(self, value):
        self.value = list(value)

    def __call__(self):
        return self.value


def wait_until(pred, timeout=2.0, step=0.005):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(step)
    return pred()


def assert_close(wrench, truth, noise=NOISE, quant=(0.01,) * 3 + (0.0005,) * 3):
    for i, (w, t) in enumerate(zip(wrench, truth, strict=True)):
        sigma = noise if i < 3 else noise / 100
        assert abs(w - t) <= 5 * sigma + quant[i] + 1e-9, (i, w, t)


def no_sensor_threads(prefix=("optoforce", "mock-optoforce")):
    return not [t for t in threading.enumerate() if t.name.startswith(prefix)]


def advances(drv, dt=0.08):
    a = drv.latest()
    time.sleep(dt)
    b = drv.latest()
    return a is not None and b is not None and b.counter != a.counter


# ----------------------------------------------------------------- UDP / RDT


@pytest.fixture
def rdt():
    src = Source(TRUE)
    mock = MockRdtSensor(HOST, src, port=0, rate_hz=1000.0, noise_std=NOISE, seed=1)
    mock.start()
    yield mock, src
    mock.stop()


def test_rdt_driver_streams_source(rdt):
    mock, src = rdt
    drv = UdpRdtDriver(HOST, mock.port, rate_hz=500, filter_code=0)
    assert isinstance(drv, ForceSensorDriver)
    drv.open()
    try:
        assert mock.rate_hz == 500 and mock.filter_code == 0
        assert wait_until(lambda: drv.stats()["frames"] >= 20)
        s = drv.latest()
        assert isinstance(s, ForceSample) and s.valid
        assert abs(s.t_host - time.monotonic()) < 0.5
        assert_close(s.wrench, TRUE, quant=(1e-4,) * 3 + (1e-5,) * 3)
        src.value = [-50.0, 0.0, 10.0, 1.0, 2.0, -3.0]
        time.sleep(0.03)
        assert_close(drv.latest().wrench, src.value, quant=(1e-4,) * 3 + (1e-5,) * 3)
        st = drv.stats()
        for key in ("frames", "bad_checksum", "counter_gaps", "lost", "reordered", "invalid"):
            assert key in st
        assert st["lost"] == 0 and st["invalid"] == 0
        assert drv.settings()["rate_hz"] == 500
        assert drv.serial_number() is None
    finally:
        drv.close()
    assert not mock.streaming  # stop sent on close
    assert drv._sock is None


def test_rdt_bias_and_filter(rdt):
    mock, src = rdt
    with UdpRdtDriver(HOST, mock.port, rate_hz=1000, filter_code=3, bias=True) as drv:
        assert mock.filter_code == 3
        time.sleep(0.05)
        assert_close(drv.latest().wrench, [0.0] * 6, noise=NOISE * 2)
    with UdpRdtDriver(HOST, mock.port, rate_hz=1000, filter_code=0, bias=False) as drv:
        time.sleep(0.02)
        assert_close(drv.latest().wrench, TRUE, quant=(1e-4,) * 3 + (1e-5,) * 3)


def test_rdt_stall_and_overload(rdt):
    mock, src = rdt
    with UdpRdtDriver(HOST, mock.port, rate_hz=1000, filter_code=0) as drv:
        assert advances(drv)
        mock.stall = True
        time.sleep(0.03)
        assert not advances(drv)
        mock.stall = False
        assert wait_until(lambda: drv.stats()["lost"] > 0)  # sequence ran on during stall
        assert advances(drv)
        mock.overload = True
        assert wait_until(lambda: not drv.latest().valid)
        s = drv.latest()
        assert s.wrench == pytest.approx((200.0, -200.0, 200.0, 10.0, -10.0, 10.0))
        assert drv.stats()["invalid"] > 0
        mock.overload = False
        assert wait_until(lambda: drv.latest().valid)


def test_rdt_mock_sample_count_and_malformed(rdt):
    mock, _ = rdt
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.settimeout(0.5)
        sock.connect((HOST, mock.port))
        for junk in (b"", b"\x12\x34", b"\x00" * 8, encode_rdt_request(0x7777, 0), b"x" * 9):
            sock.send(junk)
        sock.send(encode_rdt_request(RDT_CMD_START, 5))
        seqs = []
        for _ in range(5):
            seqs += [r.sequence for r in decode_rdt_records(sock.recv(1024))]
        assert seqs == [1, 2, 3, 4, 5]
        sock.settimeout(0.05)
        with pytest.raises(TimeoutError):
            sock.recv(1024)
        assert mock.malformed == 5
        sock.send(encode_rdt_request(RDT_CMD_STOP))
    finally:
        sock.close()


def test_rdt_open_timeout_leaves_nothing():
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind((HOST, 0))
    port = probe.getsockname()[1]
    probe.close()
    drv = UdpRdtDriver(HOST, port, start_retries=2, retry_interval=0.05)
    with pytest.raises(TimeoutError):
        drv.open()
    assert drv._sock is None and no_sensor_threads()


def test_rdt_two_trials_leave_nothing():
    src = Source(TRUE)
    for _ in range(2):
        mock = MockRdtSensor(HOST, src, port=0, noise_std=NOISE, seed=2)
        mock.start()
        drv = UdpRdtDriver(HOST, mock.port, rate_hz=1000, filter_code=0)
        drv.open()
        assert wait_until(lambda d=drv: d.latest() is not None)
        drv.close()
        drv.close()  # idempotent
        mock.stop()
        assert mock._sock is None
    assert no_sensor_threads()


# ----------------------------------------------------------------- USB / pty


@pytest.fixture
def daq():
    src = Source(TRUE)
    mock = MockUsbDaq(src, rate_hz=100.0, noise_std=NOISE, seed=3)
    mock.start()
    yield mock, src
    mock.stop()


def test_usb_requires_sensitivities(daq):
    mock, _ = daq
    for bad in (None, (1.0,) * 5, (1.0, 1.0, 1.0, 1.0, 1.0, 0.0)):
        with pytest.raises(ValueError):
            UsbDaqDriver(mock.port, bad)


def test_usb_driver_streams_source(daq):
    mock, src = daq
    assert os.path.exists(mock.port)
    drv = UsbDaqDriver(mock.port, MOCK_USB_SENSITIVITIES, rate_hz=1000, filter_code=0)
    assert isinstance(drv, ForceSensorDriver)
    drv.open()
    try:
        assert mock.configs[-1] == (1, 0, 0) and mock.rate_hz == 1000
        assert drv.serial_number() == "HEXSIM01"
        assert wait_until(lambda: drv.stats()["frames"] >= 20)
        s = drv.latest()
        assert s.valid
        assert_close(s.wrench, TRUE)
        src.value = [-50.0, 0.0, 10.0, 1.0, 2.0, -3.0]
        time.sleep(0.03)
        assert_close(drv.latest().wrench, src.value)
        st = drv.stats()
        assert st["bad_checksum"] == 0 and st["counter_gaps"] == 0 and st["invalid"] == 0
        cfg = drv.settings()
        assert cfg["rate_hz"] == 1000 and cfg["config_result"] == 0
        assert cfg["sensitivities"] == list(MOCK_USB_SENSITIVITIES)
    finally:
        drv.close()
    assert drv._serial is None and no_sensor_threads("optoforce")


def test_usb_zero_and_1khz_counter():
    src = Source(TRUE)
    with MockUsbDaq(src, noise_std=NOISE, seed=4, counter_step="1kHz") as mock:
        with UsbDaqDriver(
            mock.port, MOCK_USB_SENSITIVITIES, rate_hz=100, filter_code=0, zero=True
        ) as drv:
            assert mock.configs[-1] == (10, 0, 255)
            assert wait_until(lambda: drv.stats()["frames"] >= 5)
            assert_close(drv.latest().wrench, [0.0] * 6, noise=2 * NOISE)
            assert drv.settings()["counter_step"] == 10
            assert drv.stats()["counter_gaps"] == 0


def test_usb_stall_and_overload(daq):
    mock, _ = daq
    with UsbDaqDriver(mock.port, MOCK_USB_SENSITIVITIES, rate_hz=1000, filter_code=0) as drv:
        assert advances(drv)
        mock.stall = True
        time.sleep(0.03)
        assert not advances(drv)
        mock.stall = False
        assert wait_until(lambda: drv.stats()["counter_gaps"] > 0)
        assert drv.stats()["lost"] > 10
        mock.overload = True
        assert wait_until(lambda: not drv.latest().valid)
        assert drv.latest().wrench == pytest.approx((200.0, -200.0, 200.0, 10.0, -10.0, 10.0))
        assert drv.stats()["invalid"] > 0
        mock.overload = False
        assert wait_until(lambda: drv.latest().valid)


def test_usb_mock_ignores_bad_command(daq):
    mock, _ = daq
    fd = os.open(mock.port, os.O_RDWR | os.O_NOCTTY)
    try:
        os.write(fd, bytes.fromhex("AA0032030A040000EE"))  # wrong checksum
        time.sleep(0.05)
        assert mock.malformed >= 1 and mock.configs == []
    finally:
        os.close(fd)


def test_usb_two_trials_leave_nothing():
    src = Source(TRUE)
    fds_before = len(os.listdir("/proc/self/fd"))
    for _ in range(2):
        with MockUsbDaq(src, seed=5) as mock:
            drv = UsbDaqDriver(mock.port, MOCK_USB_SENSITIVITIES, rate_hz=1000, filter_code=1)
            drv.open()
            assert drv.latest() is not None
            drv.close()
            drv.close()
    assert no_sensor_threads()
    assert len(os.listdir("/proc/self/fd")) <= fds_before


# ----------------------------------------------------------------- one sensor model, arrival
# stamps, the sample queue, the configuration watch, the external bias command


def _fz_samples(drv, n, timeout=3.0):
    got = []
    deadline = time.monotonic() + timeout
    while len(got) < n and time.monotonic() < deadline:
        got += drv.drain()
        time.sleep(0.01)
    return got


def test_mock_errors_act_along_the_contact_axis_and_noise_is_referred_to_the_output():
    from semiactive.models.sensor import SensorErrors

    src = Source(TRUE)
    errors = SensorErrors(bias=2.0, noise_std=0.2)
    with MockRdtSensor(HOST, src, port=0, rate_hz=1000.0, seed=7, errors=errors,
                       direction=(0.0, 0.6, 0.8)) as mock:
        # a 50 Hz device filter smooths the true force, not the output-referred noise
        with UdpRdtDriver(HOST, mock.port, rate_hz=1000, filter_code=3) as drv:
            time.sleep(0.1)  # the filter settles (time constant 3 ms)
            drv.drain()
            samples = _fz_samples(drv, 400)
    assert len(samples) >= 400
    w = [s.wrench for s in samples]
    import numpy as np

    w = np.array(w)
    assert w[:, 0].mean() == pytest.approx(TRUE[0], abs=0.05)                # no bias on Fx
    assert w[:, 1].mean() == pytest.approx(TRUE[1] + 0.6 * 2.0, abs=0.05)
    assert w[:, 2].mean() == pytest.approx(TRUE[2] + 0.8 * 2.0, abs=0.05)
    assert w[:, 2].std() == pytest.approx(0.2, rel=0.15)
    assert w[:, 5].std() == pytest.approx(0.002, rel=0.15)                   # torques / 100


def test_dropped_samples_show_as_sequence_gaps():
    from semiactive.models.sensor import SensorErrors

    with MockRdtSensor(HOST, Source(TRUE), port=0, rate_hz=1000.0, seed=8,
                       errors=SensorErrors(drop=0.3)) as mock:
        with UdpRdtDriver(HOST, mock.port, rate_hz=1000, filter_code=0) as drv:
            assert wait_until(lambda: drv.stats()["frames"] >= 300)
            st = drv.stats()
    assert mock.samples_dropped > 0
    assert st["lost"] >= 0.5 * mock.samples_dropped - 5  # the lost samples the driver saw
    assert 0.2 < mock.samples_dropped / mock.samples_generated < 0.4


def test_udp_arrival_is_the_kernel_stamp_not_the_read_time():
    """A datagram that waits 50 ms in the socket before we read it keeps its arrival time."""
    from semiactive.worlds.optoforce.codec import encode_rdt_record

    rx = UdpRdtDriver(HOST, 1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((HOST, 0))
        sock.setsockopt(socket.SOL_SOCKET, 35, 1)  # SO_TIMESTAMPNS on Linux
        rx._kernel_stamps = True
        t_before = time.monotonic()
        tx.sendto(encode_rdt_record(1, 1, 0, [0] * 6), sock.getsockname())
        t_sent = time.monotonic()
        time.sleep(0.05)
        n, t_host, t_arr = rx._recv(sock, bytearray(64))
    finally:
        sock.close()
        tx.close()
    assert n == 36 and rx.stats()["stamp_fallbacks"] == 0
    assert t_before - 1e-3 <= t_arr <= t_sent + 1e-3  # stamped when it arrived (loopback)
    assert t_host - t_arr >= 0.05 - 1e-3             # ... not when it was read


def test_arrival_stamp_conversion_refuses_a_clock_step():
    from semiactive.worlds.optoforce.driver_base import arrival_from_stamp

    assert arrival_from_stamp(1_000_000_000, 1_020_000_000, 50.0) == pytest.approx(49.98)
    assert arrival_from_stamp(1_030_000_000, 1_020_000_000, 50.0) is None  # from the future
    assert arrival_from_stamp(0, 60_000_000_000, 50.0) is None             # a minute old


def test_drain_hands_over_every_sample_once_in_order(rdt):
    mock, _ = rdt
    with UdpRdtDriver(HOST, mock.port, rate_hz=1000, filter_code=0) as drv:
        got = _fz_samples(drv, 200)
        rest = drv.drain()
        seqs = [s.counter for s in got + rest]
        assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
        assert all(s.t_arrival <= s.t_host for s in got)
        assert drv.settings()["arrival_stamp"] == "kernel"


def test_rdt_configuration_watch_sees_a_restart_from_elsewhere(rdt):
    mock, _ = rdt
    with UdpRdtDriver(HOST, mock.port, rate_hz=1000, filter_code=0) as drv:
        assert wait_until(lambda: drv.stats()["frames"] >= 20)
        assert drv.configuration_changed() is None
        other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:  # another host stops and restarts the stream: the sequence starts over
            other.sendto(encode_rdt_request(RDT_CMD_STOP), (HOST, mock.port))
            time.sleep(0.02)
            drv._send(RDT_CMD_START, 0)
        finally:
            other.close()
        assert wait_until(lambda: drv.configuration_changed() is not None)
        assert "restarted" in drv.configuration_changed()


def test_rate_watch_flags_an_output_rate_far_from_the_configured_one():
    from collections import deque

    from semiactive.worlds.optoforce.driver_base import ThreadedDriver

    d = ThreadedDriver(1.0)
    d._arrivals = deque(0.01 * i for i in range(100))        # 100 Hz
    assert d._rate_changed(100.0) is None and d._rate_changed(120.0) is None
    assert "rate 100 Hz, configured 1000 Hz" in d._rate_changed(1000.0)
    d._arrivals = deque(0.01 * i for i in range(10))         # too short a span to judge
    assert d._rate_changed(1000.0) is None


@pytest.mark.parametrize("how", ["inject", "udp"])
def test_external_bias_command_rezeroes_the_mock(rdt, how):
    """Issue 13's probe: one bias datagram re-zeroes the sensor. RDT gives no read-back of
    it: the driver's configuration watch stays silent (core/sensor_check sees the step)."""
    mock, _ = rdt
    with UdpRdtDriver(HOST, mock.port, rate_hz=1000, filter_code=0) as drv:
        assert wait_until(lambda: drv.latest() is not None)
        assert drv.latest().wrench[2] == pytest.approx(TRUE[2], abs=0.5)
        if how == "inject":
            mock.inject("bias-cmd")
        else:
            other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            other.sendto(encode_rdt_request(0x0042, 0xFF), (HOST, mock.port))
            other.close()
        assert wait_until(lambda: abs(drv.latest().wrench[2]) < 0.5)
        assert drv.configuration_changed() is None
    assert mock.biased


def test_sensor_fault_specs():
    from semiactive.mock.optoforce import parse_sensor_fault

    assert parse_sensor_fault("bias-cmd@2.5") == ("bias-cmd", 2.5)
    for bad in ("bias@1", "bias-cmd@x", "bias-cmd@-1", "bias-cmd@nan"):
        with pytest.raises(ValueError):
            parse_sensor_fault(bad)


def test_usb_configuration_watch_sees_a_second_configuration():
    from semiactive.worlds.optoforce.codec import encode_config_command

    with MockUsbDaq(Source(TRUE), seed=9) as mock:
        with UsbDaqDriver(mock.port, MOCK_USB_SENSITIVITIES, rate_hz=100, filter_code=2) as drv:
            assert wait_until(lambda: drv.reported_configuration()["config_replies"] == 1)
            assert drv.reported_configuration()["config_result"] == 0
            assert drv.configuration_changed() is None
            drv._serial.write(encode_config_command(100, 4, True))  # someone reconfigures
            assert wait_until(lambda: drv.configuration_changed() is not None)
            assert "configuration commands" in drv.configuration_changed()


def test_usb_samples_are_all_queued_with_the_read_time_as_arrival():
    with MockUsbDaq(Source(TRUE), seed=10) as mock:
        with UsbDaqDriver(mock.port, MOCK_USB_SENSITIVITIES, rate_hz=1000, filter_code=0) as drv:
            got = _fz_samples(drv, 100)
    counters = [s.counter for s in got]
    assert len(got) >= 100 and counters == sorted(counters)
    assert all(s.t_arrival == s.t_host for s in got)
