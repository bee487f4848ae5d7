"""The trial records survive: whole CSV lines or nothing (also on a full disk), a write
failure reported instead of raised, JSON sidecars replaced atomically, and readers that name
the file and the problem in one line."""

import errno
import io
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semiactive.trial import files, recorder
from semiactive.trial.files import write_json
from semiactive.trial.recorder import COLUMNS, CsvRecorder, TrialFileError, read_csv, read_summary

HEADER_BYTES = len(",".join(COLUMNS)) + 1


class FullDisk(io.FileIO):
    """A file on a disk with ``budget`` free bytes: like the kernel, a write that does not fit
    is short (what fits), the next one fails with ENOSPC."""

    def __init__(self, path, budget: int):
        super().__init__(path, "wb")
        self.budget = budget

    def write(self, b):
        if self.budget <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        n = super().write(bytes(b)[: self.budget])
        self.budget -= n
        return n


def _row(i: int) -> list[float]:
    """Row ``i`` (i < 900); every row formats to the same length."""
    r = [100.25 + i] * len(COLUMNS)
    r[1] = math.nan
    r[2] = -math.inf
    return r


def test_rows_read_back_as_written(tmp_path):
    with CsvRecorder(tmp_path / "t.csv") as rec:
        for i in range(5):
            rec.write(_row(i))
    assert rec.error is None and rec.rows == rec.rows_on_disk == 5
    cols = read_csv(tmp_path / "t.csv", strict=True)
    assert list(cols) == list(COLUMNS)
    np.testing.assert_array_equal(cols["timestamp"], [100.25, 101.25, 102.25, 103.25, 104.25])
    assert np.isnan(cols[COLUMNS[1]]).all() and (cols[COLUMNS[2]] == -np.inf).all()


def test_a_row_of_the_wrong_length_is_a_programming_error(tmp_path):
    with CsvRecorder(tmp_path / "t.csv") as rec, pytest.raises(ValueError, match="expected"):
        rec.write([1.0, 2.0])


@pytest.mark.parametrize("flush_interval", [0.0, 3600.0])  # every row / only at close
@pytest.mark.parametrize("rows_that_fit", [0, 1, 7, 39])
@pytest.mark.parametrize("extra", [0, 1, 100])  # bytes of the next line that still fit
def test_disk_full_keeps_whole_lines_and_reports(tmp_path, flush_interval, rows_that_fit,
                                                 extra):
    line = len(",".join(map(recorder._fmt, _row(0)))) + 1
    budget = HEADER_BYTES + rows_that_fit * line + extra
    path = tmp_path / "t.csv"
    rec = CsvRecorder(path, flush_interval=flush_interval,
                      opener=lambda p: FullDisk(p, budget))
    raised = []
    for i in range(60):
        try:
            rec.write(_row(i))
        except recorder.RecordingError as e:  # once, on the write that met the full disk
            raised.append(str(e))
    rec.close()  # quiet
    assert raised == ([rec.error] if flush_interval == 0.0 else [])
    text = path.read_bytes().decode()
    assert text.endswith("\n")  # no torn line
    kept = read_csv(path)["timestamp"]
    assert rec.error is not None and "No space left on device" in rec.error
    assert str(path) in rec.error and "\n" not in rec.error
    assert kept.size == rec.rows_on_disk == rec.rows
    assert rec.rows + rec.dropped == 60
    np.testing.assert_array_equal(kept, np.arange(kept.size) + 100.25)  # the first rows, in order
    assert kept.size == rows_that_fit  # every whole line that fitted is kept, row by row or not


def test_the_failure_is_raised_once_then_recording_is_quiet(tmp_path):
    rec = CsvRecorder(tmp_path / "t.csv", flush_interval=0.0,
                      opener=lambda p: FullDisk(p, HEADER_BYTES + 10))
    with pytest.raises(recorder.RecordingError) as e:
        rec.write(_row(0))
    assert isinstance(e.value, OSError) and e.value.errno == errno.ENOSPC
    assert str(e.value) == rec.error and "No space left on device" in rec.error
    rec.write(_row(1))  # the stop row, a retract: dropped, not raised
    rec.flush()
    rec.close()
    assert rec.dropped == 2 and rec.rows_on_disk == 0


def test_a_failure_found_at_close_is_raised_by_the_with_block(tmp_path):
    with pytest.raises(recorder.RecordingError, match="No space left on device"):  # noqa: PT012
        with CsvRecorder(tmp_path / "t.csv", flush_interval=3600.0,
                         opener=lambda p: FullDisk(p, HEADER_BYTES + 10)) as rec:
            rec.write(_row(0))  # buffered: the failure shows at close
    assert rec.error is not None


def test_header_that_cannot_be_written_refuses_the_trial(tmp_path):
    with pytest.raises(OSError) as e:
        CsvRecorder(tmp_path / "t.csv", opener=lambda p: FullDisk(p, 5))
    assert e.value.errno == errno.ENOSPC


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_the_kernels_full_device_refuses_at_the_header():
    with pytest.raises(OSError) as e:
        CsvRecorder("/dev/full")
    assert e.value.errno == errno.ENOSPC


def test_write_json_is_atomic(tmp_path, monkeypatch):
    p = tmp_path / "summary.json"
    write_json(p, {"stop_reason": "completed", "peak_force_N": math.inf})
    assert json.loads(p.read_text()) == {"stop_reason": "completed", "peak_force_N": None}
    real = files._write_file

    def half_then_full(path, payload):
        real(path, payload[: len(payload) // 2])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(files, "_write_file", half_then_full)
    with pytest.raises(OSError):
        write_json(p, {"stop_reason": "force_limit", "note": "x" * 1000})
    assert json.loads(p.read_text())["stop_reason"] == "completed"  # the old file, whole
    assert sorted(x.name for x in tmp_path.iterdir()) == ["summary.json"]  # no temp file
    monkeypatch.undo()
    with pytest.raises(TypeError):
        write_json(p, {"bad": object()})
    assert json.loads(p.read_text())["stop_reason"] == "completed"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["summary.json"]


def test_a_summary_that_cannot_be_written_still_says_why_the_trial_ended(tmp_path,
                                                                         monkeypatch):
    from semiactive.trial.files import write_summary

    p = tmp_path / "summary.json"
    assert write_summary(p, {"stop_reason": "completed"}) is None
    assert json.loads(p.read_text()) == {"stop_reason": "completed"}

    def full(path, payload):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(files, "_write_file", full)
    line = write_summary(p, {"stop_reason": "force_limit"})
    assert line == (f"{p}: not written (No space left on device), nor beside it; the trial "
                    "ended: force_limit")
    assert json.loads(p.read_text()) == {"stop_reason": "completed"}  # the old one, whole


def test_a_summary_the_folder_refuses_goes_beside_it_and_says_where(tmp_path, monkeypatch):
    from semiactive.trial.files import summary_fallbacks, write_summary

    folder = tmp_path / "trial"
    folder.mkdir()
    p = folder / "summary.json"
    real = files._write_file

    def full_inside(path, payload):
        if Path(path).parent == folder:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(path, payload)

    monkeypatch.setattr(files, "_write_file", full_inside)
    line = write_summary(p, {"stop_reason": "force_limit"})
    beside = summary_fallbacks(p)[0]
    assert beside == tmp_path / "trial.summary.json"
    assert line == (f"{p}: not written (No space left on device); written to {beside} "
                    "instead; the trial ended: force_limit")
    assert json.loads(beside.read_text()) == {"stop_reason": "force_limit"}
    assert not p.exists()


class ReservedDisk:
    """A file on a disk that is full while the trial's reserve file exists."""

    def __init__(self, path, reserve):
        self._f = open(path, "wb", buffering=0)  # noqa: SIM115
        self.reserve = reserve
        self.closed = False

    def write(self, b):
        if self.reserve.exists() and self._f.tell() > HEADER_BYTES:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return self._f.write(b)

    def __getattr__(self, name):
        return getattr(self._f, name)

    def close(self):
        self.closed = True
        self._f.close()


def test_a_full_disk_spends_the_reserve_on_the_last_rows_and_stops_the_trial(tmp_path):
    """The reserve set aside at the start is given up when the disk fills: the rows the disk
    refused and every later one (the stop row) are kept, and the write that met the full disk
    raises once so that the loop stops the robot."""
    reserve = files.reserve_space(tmp_path)
    assert reserve.stat().st_size == files.RESERVE_BYTES
    path = tmp_path / "t.csv"
    rec = CsvRecorder(path, flush_interval=0.0, opener=lambda p: ReservedDisk(p, reserve),
                      reserve=reserve)
    raised = []
    for i in range(10):
        try:
            rec.write(_row(i))
        except recorder.RecordingError as e:
            raised.append(str(e))
    rec.close()
    assert len(raised) == 1 and "disk full" in raised[0] and rec.error is None
    assert not reserve.exists()
    np.testing.assert_array_equal(read_csv(path)["timestamp"], np.arange(10) + 100.25)


def test_append_line_is_whole_or_nothing(tmp_path):
    from semiactive.trial.files import append_line

    p = tmp_path / "trial.csv"
    p.write_text("timestamp,F\n0.0,1.0\n")
    append_line(p, "0.01,2.0\n")
    assert p.read_text() == "timestamp,F\n0.0,1.0\n0.01,2.0\n"

    class AppendFull(FullDisk):  # room for 3 more bytes
        def __init__(self, path):
            io.FileIO.__init__(self, path, "ab")
            self.budget = 3

    with pytest.raises(OSError) as e:
        append_line(p, "0.02,nan\n", opener=AppendFull)
    assert e.value.errno == errno.ENOSPC
    assert p.read_text() == "timestamp,F\n0.0,1.0\n0.01,2.0\n"  # as it was


def _csv(tmp_path, text: str) -> Path:
    p = tmp_path / "trial.csv"
    p.write_bytes(text.encode() if isinstance(text, str) else text)
    return p


HEAD = "timestamp,F,phase\n"


@pytest.mark.parametrize("text, problem", [
    ("", "empty file"),
    ("\n\n", "empty file"),
    ("hello world\x00\x01garbage\n1,2\n", "not a trial.csv"),
    (b"\xff\xfe\x00binary", "not a text file"),
    (HEAD, "no data rows"),
    ("timestamp,phase\n0.0,1\n", "missing column F"),
    ("timestamp\n0.0\n", "missing columns F, phase"),
    (HEAD + "0.0,1,1\n0.01,2\n0.02,3,1\n", "line 3: torn or malformed row (2 of 3 fields)"),
    (HEAD + "0.0,1,1\n0.01,abc,1\n", "line 3: torn or malformed row (F = 'abc' is not a number)"),
])
def test_strict_read_names_file_and_problem(tmp_path, text, problem):
    p = _csv(tmp_path, text)
    with pytest.raises(TrialFileError) as e:
        read_csv(p, strict=True, require=("timestamp", "F", "phase"))
    msg = str(e.value)
    assert msg.startswith(f"{p}: ") and problem in msg and "\n" not in msg


def test_lenient_read_stops_at_a_torn_row_strict_read_does_not_hide_it(tmp_path):
    p = _csv(tmp_path, HEAD + "0.0,1,1\n0.01,2\n0.02,3,1\n")
    assert read_csv(p)["F"].tolist() == [1.0]
    with pytest.raises(TrialFileError, match="line 3"):
        read_csv(p, strict=True)


def test_unterminated_last_line_is_skipped_with_a_note(tmp_path):
    p = _csv(tmp_path, HEAD + "0.0,1,1\n0.01,2,1\n0.02,3")
    notes: list[str] = []
    cols = read_csv(p, strict=True, notes=notes)
    assert cols["F"].tolist() == [1.0, 2.0]
    assert notes == [f"{p}: line 4: unterminated last line skipped (2 of 3 fields)"]


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(TrialFileError, match="file not found"):
        read_csv(tmp_path / "nope.csv", strict=True)
    with pytest.raises(TrialFileError, match="is a folder"):
        read_csv(tmp_path, strict=True)


@pytest.mark.parametrize("text, problem", [
    ("", "empty file"),
    ("{not json", "not valid JSON"),
    ("[1, 2]", "expected a JSON object, found a list"),
    ("{}", "no stop_reason"),
    ('{"stop_reason": 3}', "stop_reason is an integer, expected a string"),
    ('{"stop_reason": "completed", "peak_force_N": "12"}',
     "peak_force_N is a string, expected a number or null"),
    ('{"stop_reason": "completed", "samples": -1}', "samples is an integer, expected a "
     "non-negative integer"),
    ('{"stop_reason": "completed", "samples": 1.5}', "samples is a number"),
    ('{"stop_reason": "completed", "k_e_estimate": true}', "k_e_estimate is a boolean"),
    ('{"stop_reason": "completed", "loop": []}', "loop is a list, expected an object"),
    ('{"stop_reason": "completed", "loop": {"overruns": "many"}}', "loop.overruns is a string"),
    ("[" * 100000 + "]" * 100000, "not valid JSON"),
])
def test_summary_with_wrong_types_is_one_line(tmp_path, text, problem):
    p = tmp_path / "summary.json"
    p.write_text(text)
    with pytest.raises(TrialFileError) as e:
        read_summary(p)
    assert str(e.value).startswith(f"{p}: ") and problem in str(e.value)
    assert "\n" not in str(e.value)


def test_summary_of_a_good_file_reads_back(tmp_path):
    p = tmp_path / "summary.json"
    good = {"mode": "simulate", "stop_reason": "completed", "peak_force_N": 12.5,
            "settling_time_s": None, "samples": 600, "contact_losses": 0,
            "loop": {"rate_hz": 100.0, "period_ms_p50": None, "overruns": 0},
            "something_new": [1, 2]}
    write_json(p, good)
    assert read_summary(p) == good


_settings = settings(max_examples=150, deadline=None,
                     suppress_health_check=[HealthCheck.function_scoped_fixture])


@_settings
@given(st.binary(max_size=400) | st.text(alphabet="timestamp,F0123456789.e-nai\n\r ",
                                         max_size=400))
def test_any_bytes_read_strictly_give_columns_or_one_line(tmp_path, data):
    p = tmp_path / "trial.csv"
    p.write_bytes(data if isinstance(data, bytes) else data.encode())
    try:
        cols = read_csv(p, strict=True, require=("timestamp",))
    except TrialFileError as e:
        assert str(e).startswith(f"{p}: ") and "\n" not in str(e)
    else:
        n = {v.size for v in cols.values()}
        assert len(n) == 1 and n.pop() > 0  # equal-length columns, at least one row


_json = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(),
                     lambda c: st.lists(c, max_size=4)
                     | st.dictionaries(st.text(max_size=8), c, max_size=4), max_leaves=12)
_summaryish = st.dictionaries(
    st.sampled_from(sorted(recorder.SUMMARY_TYPES) + ["x"]), _json, max_size=6).map(
    lambda d: {"stop_reason": "completed", **d})


@_settings
@given(_json | _summaryish)
def test_any_json_read_as_a_summary_gives_a_dict_or_one_line(tmp_path, value):
    p = tmp_path / "summary.json"
    p.write_text(json.dumps(value))
    try:
        s = read_summary(p)
    except TrialFileError as e:
        assert str(e).startswith(f"{p}: ") and "\n" not in str(e)
    else:
        assert isinstance(s, dict) and isinstance(s["stop_reason"], str)
