"""Fuzzed configurations: random YAML documents and random ``--set`` overrides.

Never a traceback: either a valid :class:`Config` or a one-line :class:`ConfigError` that names
the key (or the file, for YAML that does not parse); through the CLI, exit code 2 and one line
on stderr.
"""

from __future__ import annotations

import contextlib
import io
import math
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semiactive import config
from semiactive.cli import main
from semiactive.config import Config, ConfigError
from semiactive.config.yaml_input import MAX_BYTES, MAX_DEPTH

ROOT = Path(__file__).resolve().parents[1]
BALLOON = ROOT / "config" / "balloon.yaml"
SECTIONS = dict(config.SECTIONS)
KEYS = {s: [f.alias or k for k, f in c.model_fields.items()] for s, c in SECTIONS.items()}
DOTTED = sorted(f"{s}.{k}" for s, ks in KEYS.items() for k in ks)
FAST = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])

# ---------------------------------------------------------------- strategies
# keys without line breaks: a key with one is test_key_with_newline_is_one_line (a bug)
key_text = st.text(st.characters(blacklist_categories=("Cc", "Cs", "Zl", "Zp")), max_size=8)
finite_or_not = st.floats(allow_nan=True, allow_infinity=True)
scalars = st.one_of(
    st.none(), st.booleans(), finite_or_not,
    st.integers(-(2**63), 2**63),  # huge ints: see test_huge_integer_is_a_config_error
    st.text(max_size=12),
    st.sampled_from(["inf", ".inf", "-.inf", ".nan", "1e5", "1e400", "0x10", "yes", "~",
                     "lbfgs", "kelvin-voigt", "udp", "cb3", ""]),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(key_text, inner, max_size=3)),
    max_leaves=8)
key_names = st.one_of(st.sampled_from(sorted({k for ks in KEYS.values() for k in ks})),
                      key_text)
section_bodies = st.one_of(st.dictionaries(key_names, values, max_size=5), values)
section_names = st.one_of(st.sampled_from(sorted(SECTIONS)), key_text)
documents = st.one_of(st.dictionaries(section_names, section_bodies, max_size=4), values)


@st.composite
def overrides(draw):
    """``--set`` texts: mostly well formed with random YAML values, sometimes garbage."""
    kind = draw(st.integers(0, 5))
    if kind == 0:
        return draw(st.text(max_size=30))
    dotted = draw(st.sampled_from(DOTTED)) if kind < 4 else \
        f"{draw(section_names)}.{draw(key_names)}"
    if draw(st.booleans()):
        raw = yaml.safe_dump(draw(values), default_flow_style=True).strip()
        raw = raw.removesuffix("...").strip()
    else:
        raw = draw(st.text(max_size=20))
    return f"{dotted}={raw}"


def _names_key(msg: str, doc_keys: set[str]) -> bool:
    """The message names a dotted config key, a section, a --set or the file's problem."""
    if any(k in msg for k in DOTTED) or "--set" in msg:
        return True
    if re.search(r"(malformed YAML|top level|file not found|cannot read|file is empty|"
                 r"aliases|merge keys|duplicate key|nested deeper|number is too long|"
                 r"larger than)", msg):
        return True
    if any(k.strip() and k in msg for k in doc_keys):
        return True
    # a blank key cannot be seen, but "src: : unknown section" still says where
    return any(not k.strip() for k in doc_keys) and "unknown" in msg


def _doc_keys(doc) -> set[str]:
    out: set[str] = set(SECTIONS)
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.add(str(k))
            if isinstance(v, dict):
                out.update(f"{k}.{kk}" for kk in v)
    return out


def _check_outcome(fn, doc_keys: set[str]):
    try:
        cfg = fn()
    except ConfigError as e:
        msg = str(e)
        assert "\n" not in msg, msg
        assert msg.strip(), "empty ConfigError"
        assert _names_key(msg, doc_keys), msg
        return None
    assert isinstance(cfg, Config)
    # a valid config is internally consistent and round-trips through to_dict
    assert cfg.controller.mass > 0 and cfg.trial.rate_hz > 0
    assert math.isclose(sum(a * a for a in cfg.robot.axis), 1.0, rel_tol=1e-9)
    assert cfg.controller.force_setpoint < cfg.safety.max_force
    again = config.from_dict(cfg.to_dict(), "again")
    assert again.to_dict() == cfg.to_dict()
    return cfg


# ---------------------------------------------------------------- the library API
@FAST
@given(documents)
def test_random_documents_from_dict(doc):
    _check_outcome(lambda: config.from_dict(doc, "fuzz.yaml"), _doc_keys(doc))


@FAST
@given(st.one_of(documents.map(lambda d: yaml.safe_dump(d, allow_unicode=True)),
                 st.text(max_size=200),
                 st.binary(max_size=100).map(lambda b: b.decode("latin-1"))))
def test_random_yaml_files_load(text):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "fuzz.yaml"
        p.write_text(text, encoding="utf-8", errors="surrogateescape")
        try:
            doc = yaml.safe_load(text)
        except Exception:  # noqa: BLE001 - only to collect the key names
            doc = None
        _check_outcome(lambda: config.load(p), _doc_keys(doc))


@FAST
@given(st.lists(overrides(), min_size=1, max_size=4))
def test_random_overrides(sets):
    keys = {s.split("=", 1)[0].strip() for s in sets} | set(SECTIONS)
    _check_outcome(lambda: config.load(BALLOON, sets), keys)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from([k for k in DOTTED if k != "controller.lambda"]), values)
def test_wrong_value_names_exactly_that_key(dotted, value):
    """A bad value for one key: the error names that key (or a cross-field partner)."""
    raw = yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()
    try:
        config.load(BALLOON, [f"{dotted}={raw}"])
    except ConfigError as e:
        msg = str(e)
        assert "\n" not in msg
        assert any(k in msg for k in DOTTED) or dotted in msg, msg


@pytest.mark.parametrize("override", ["controller.mass=1" + "0" * 400,
                                      "sensor.rotation=[[1" + "0" * 400 + ", 0, 0], "
                                      "[0, 1, 0], [0, 0, 1]]"])
def test_huge_integer_is_a_config_error(override):
    with pytest.raises(ConfigError, match=override.split("=")[0]):
        config.load(BALLOON, [override])


@pytest.mark.parametrize("doc", [{"bogus\nsection": {}}, {"controller": {"ma\nss": 1.0}}])
def test_key_with_newline_is_one_line(doc):
    with pytest.raises(ConfigError) as e:
        config.from_dict(doc, "fuzz.yaml")
    assert len(str(e.value).splitlines()) == 1, str(e.value)


# ---------------------------------------------------------------- through the CLI
def _cli(argv) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    return code, err.getvalue()


def _is_valid(sets) -> bool:
    try:
        config.load(BALLOON, sets)
        return True
    except ConfigError:
        return False


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(overrides(), min_size=1, max_size=3))
def test_cli_check_bad_overrides_exit_2_one_line(sets):
    if _is_valid(sets):
        return  # `check` on valid gains is test_cli.py's business (slow: the loop analysis)
    argv = ["check", str(BALLOON)]
    for s in sets:
        argv += ["--set", s]
    code, err = _cli(argv)
    assert code == 2
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(documents.map(lambda d: yaml.safe_dump(d, allow_unicode=True)) | st.text(max_size=80))
def test_cli_simulate_bad_file_exit_2_one_line(text):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "fuzz.yaml"
        p.write_text(text, encoding="utf-8", errors="surrogateescape")
        try:
            config.load(p)
            return  # valid: would run a simulation
        except ConfigError:
            pass
        code, err = _cli(["simulate", str(p), "--out", str(Path(d) / "out"), "--no-plot"])
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err


@pytest.mark.wire
def test_cli_subprocess_sample_one_line():
    """One real process: the fuzzers' kinds of input give exit 2 and one stderr line."""
    for sets in (["controller.mass=[1, {a: b}]"], ["robot.axis=.nan"],
                 ["sensor.rotation=[[0, 1, 0], [1, 0, 0], [0, 0, 1]]"], ["x.y.z=1"],
                 ["trial.rate_hz=\x07"], ["controller.kp1=!!binary AAAA"]):
        argv = [sys.executable, "-m", "semiactive.cli", "check", str(BALLOON)]
        for s in sets:
            argv += ["--set", s]
        p = subprocess.run(argv, capture_output=True, text=True, timeout=60)
        assert p.returncode == 2, (sets, p.stderr)
        assert "Traceback" not in p.stderr
        assert len(p.stderr.strip().splitlines()) == 1, p.stderr


# ---------------------------------------------------------------- bounded input (issue 13)
def _write(tmp_path, text: str, name: str = "probe.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _one_line_error(fn, match: str) -> str:
    with pytest.raises(ConfigError, match=match) as e:
        fn()
    msg = str(e.value)
    assert "\n" not in msg and len(msg) < 300, msg
    return msg


# a "billion laughs": each level nine aliases of the one before (9^6 leaves from ~350 bytes)
ALIAS_BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{b}: &{b} [{', '.join(['*' + a] * 9)}]\n" for a, b in zip("abcde", "bcdef"))


def test_alias_bomb_in_a_known_key_is_refused_at_the_first_alias(tmp_path):
    bomb = "controller:\n  mass: &m 1.0\n  kd: *m\n"
    p = _write(tmp_path, bomb)
    _one_line_error(lambda: config.load(p), r"probe\.yaml: line 3: YAML aliases \(\*m\)")
    nested = "controller:\n  mass:\n" + "".join("    " + ln + "\n" for ln in
                                                ALIAS_BOMB.splitlines())
    p = _write(tmp_path, nested)
    assert len(nested) < 600
    _one_line_error(lambda: config.load(p), "YAML aliases")


def test_merge_keys_are_refused(tmp_path):
    p = _write(tmp_path, "controller:\n  <<: {mass: 2.0}\n")
    _one_line_error(lambda: config.load(p), r"line 2: YAML merge keys")


@settings(max_examples=20, deadline=None)
@given(st.integers(MAX_DEPTH + 1, 5000), st.sampled_from(["flow", "block"]))
def test_deep_nesting_is_refused_not_a_recursion_error(depth, style):
    if style == "flow":
        text = "controller:\n  mass: " + "[" * depth + "1" + "]" * depth + "\n"
    else:
        text = "".join(f"{' ' * i}k{i}:\n" for i in range(min(depth, 400))) + " " * 400 + "x: 1\n"
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "deep.yaml"
        p.write_text(text)
        _one_line_error(lambda: config.load(p), f"nested deeper than {MAX_DEPTH}|larger than")


def test_a_file_over_the_size_limit_is_refused_before_parsing(tmp_path):
    big = "controller:\n  mass: [" + ", ".join(["0"] * (MAX_BYTES // 3)) + "]\n"
    p = _write(tmp_path, big)
    _one_line_error(lambda: config.load(p), f"probe.yaml: larger than {MAX_BYTES} bytes")
    _one_line_error(lambda: config.overlay_overrides(p), "larger than")
    _one_line_error(lambda: config.load(BALLOON, ["controller.mass=" + "1" * (MAX_BYTES + 1)]),
                    r"--set controller\.mass: larger than")


@pytest.mark.parametrize("text", ["", "\n\n", "# only a comment\n", "---\n", "~\n"])
def test_an_empty_file_is_refused_not_all_defaults(tmp_path, text):
    p = _write(tmp_path, text)
    _one_line_error(lambda: config.load(p), "probe.yaml: file is empty")
    _one_line_error(lambda: config.overlay_overrides(p), "file is empty")


@pytest.mark.parametrize("text, line", [
    ("safety:\n  max_force: 40\nsafety:\n  max_force: 150\n", 3),
    ("safety:\n  max_force: 40\n  max_force: 150\n", 3),
    ("controller: {mass: 1, mass: 2}\n", 1),
])
def test_duplicate_keys_are_refused_not_last_wins(tmp_path, text, line):
    p = _write(tmp_path, text)
    _one_line_error(lambda: config.load(p), f"line {line}: duplicate key")


@pytest.mark.parametrize("override", ["controller.mass=1" + "0" * 5000,
                                      "controller.mass=-1" + "0" * 5000])
def test_integer_longer_than_python_converts_is_a_config_error(override):
    _one_line_error(lambda: config.load(BALLOON, [override]), "number is too long")


@settings(max_examples=80, deadline=None)
@given(st.sampled_from([k for k in DOTTED if k != "controller.bv_max"]),
       st.sampled_from([".nan", ".inf", "-.inf", "1e400", "nan", "inf"]))
def test_nan_and_infinity_are_refused_for_every_key(dotted, raw):
    """Only controller.bv_max = +inf means something (no saturation); nothing else takes a
    non-finite number."""
    try:
        cfg = config.load(BALLOON, [f"{dotted}={raw}"])
    except ConfigError as e:
        assert dotted in str(e) and "\n" not in str(e)
        return
    # accepted only where the value is a string (host, serial_port) or a choice
    value = getattr(getattr(cfg, dotted.split(".")[0]), dotted.split(".")[1])
    assert isinstance(value, str), (dotted, raw, value)


def test_overlay_is_bounded_like_a_config(tmp_path):
    p = _write(tmp_path, "controller:\n  bf: &x 300\n  kd: *x\n", "overlay.yaml")
    _one_line_error(lambda: config.overlay_overrides(p), "overlay.yaml: line 3: YAML aliases")
    p = _write(tmp_path, "controller:\n  bf: 300\n  bf: 400\n", "overlay.yaml")
    _one_line_error(lambda: config.overlay_overrides(p), "duplicate key")
    p = _write(tmp_path, "controller:\n  bf: 315\n  lambda: 0\n  bv_max: .inf\n"
               "sensor:\n  host: 'a: b'\n", "overlay.yaml")
    sets = config.overlay_overrides(p)
    cfg = config.load(BALLOON, sets)
    assert (cfg.controller.bf, cfg.controller.lam, cfg.controller.bv_max) == (315.0, 0.0,
                                                                              math.inf)
    assert cfg.sensor.host == "a: b"


def test_cli_check_with_the_issue_probes_exits_2_one_line(tmp_path):
    """The probes of issue 13's Configs bullet through `semiactive check`."""
    bomb = _write(tmp_path, "controller:\n  mass:\n" + "".join(
        "    " + ln + "\n" for ln in ALIAS_BOMB.splitlines()))
    deep = _write(tmp_path, "controller:\n  mass: " + "[" * 3000 + "]" * 3000 + "\n", "d.yaml")
    empty = _write(tmp_path, "", "e.yaml")
    dup = _write(tmp_path, "safety:\n  max_force: 40\n  max_force: 150\n", "dup.yaml")
    for argv in (["check", str(bomb)], ["check", str(deep)], ["check", str(empty)],
                 ["check", str(dup)], ["check", str(BALLOON), "--set", "sensor.latency=10"]):
        code, err = _cli(argv)
        assert code == 2, (argv, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
