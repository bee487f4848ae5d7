"""Cell limits: code ceilings nothing overrides, a cell-limits file that may only lower them,
trial configs and --set that may only tighten, and the list of every limit in force.

The probes are issue 13's ("Every safety limit can be raised or removed from a trial config or
--set"): each is now refused with one line naming the key, the value and the limit's source.
"""

from __future__ import annotations

import contextlib
import io
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.cli import main
from semiactive.config import (
    CEILINGS,
    CellLimits,
    ConfigError,
    cell_limits,
    format_limits,
    limits_in_force,
    load,
    updated,
)
from semiactive.config import limits as limits_mod

ROOT = Path(__file__).resolve().parents[1]
BALLOON = ROOT / "config" / "balloon.yaml"
CEILING = {c.key: c for c in CEILINGS}


@pytest.fixture(autouse=True)
def _no_machine_cell_file(monkeypatch, tmp_path):
    """The tests choose their cell file: neither $SEMIACTIVE_LIMITS nor /etc applies."""
    monkeypatch.delenv(limits_mod.LIMITS_ENV, raising=False)
    monkeypatch.setattr(limits_mod, "DEFAULT_LIMITS_PATH", tmp_path / "absent" / "limits.yaml")


def _cell(tmp_path, text: str) -> Path:
    p = tmp_path / "limits.yaml"
    p.write_text(text)
    return p


def _refused(overrides, match, **kw) -> str:
    """The one-line refusal of BALLOON + ``overrides``; ``match`` is searched in it without
    the " (--set)" mark of an overridden key."""
    with pytest.raises(ConfigError) as e:
        load(BALLOON, overrides, **kw)
    msg = str(e.value)
    assert "\n" not in msg, msg
    assert re.search(match, msg.replace(" (--set)", "")), (match, msg)
    return msg


# ---------------------------------------------------------------- the code ceilings
@pytest.mark.parametrize("override, match", [
    ("safety.max_speed=100", r"safety\.max_speed: 100 m/s is above the limit 0.25 m/s "
                             r"\(code ceiling\)"),
    ("safety.max_speed=.inf", r"safety\.max_speed.*must be finite"),
    ("safety.max_force=.inf", r"safety\.max_force.*must be finite"),
    ("safety.max_force=1000", r"safety\.max_force: 1000 N is above the limit 200 N"),
    ("safety.max_travel=.inf", r"safety\.max_travel.*must be finite"),
    ("safety.max_travel=4.2", r"safety\.max_travel: 4.2 m is above the limit 0.5 m"),
    ("safety.max_penetration=.inf", r"safety\.max_penetration.*must be finite"),
    ("safety.max_penetration=0.5", r"safety\.max_penetration: 0.5 m is above the limit 0.25 m"),
    ("robot.watchdog_hz=0.001", r"robot\.watchdog_hz: 0.001 Hz is below the floor 10 Hz "
                                r"\(code floor\)"),
    ("robot.stop_deceleration=0.001", r"robot\.stop_deceleration: 0.001 m/s\^2 is below the "
                                      r"floor 1 m/s\^2"),
    ("robot.acceleration=1000", r"robot\.acceleration: 1000 m/s\^2 is above the limit 150"),
    ("trial.approach_accel=200", r"trial\.approach_accel: 200 m/s\^2 is above the limit 150"),
])
def test_issue_probes_are_refused_by_the_code_ceilings(override, match):
    _refused([override], match)


def test_the_five_metre_per_second_probe_is_refused():
    """Issue 13: these four --set took the mock robot to 5 m/s and 4.2 m past the stop."""
    msg = _refused(["safety.max_speed=100", "trial.approach_speed=5", "trial.approach_accel=50",
                    "robot.acceleration=50"], r"safety\.max_speed: 100 m/s is above")
    assert "safety.max_speed (--set): 100 m/s" in msg


def test_every_plant_checks_the_approach_speed():
    """Issue 13: --set simulation.plant=paper skipped "approach_speed exceeds max_speed"."""
    for plant in ("speedl", "paper"):
        _refused([f"simulation.plant={plant}", "trial.approach_speed=0.5"],
                 r"trial\.approach_speed.*0.5 m/s exceeds safety\.max_speed 0.25")
        _refused([f"simulation.plant={plant}", "trial.retract_speed=0.3"],
                 r"trial\.retract_speed.*exceeds safety\.max_speed")
        _refused([f"simulation.plant={plant}", "controller.force_setpoint=40"],
                 r"controller\.force_setpoint: must be below safety\.max_force")


def test_the_paper_plant_is_not_a_robot():
    """Section 5.1's 1 kg mass hits its wall at 2 m/s: no UR10 ceiling binds it, and no
    robot command accepts it."""
    cfg = load(ROOT / "config" / "paper_sim.yaml")
    assert cfg.trial.approach_speed == 2.0 and cfg.safety.max_force == 1000.0
    assert all(lim.bound is None for lim in limits_in_force(cfg))
    with pytest.raises(ConfigError, match=r"paper_sim\.yaml: simulation\.plant: 'paper'"):
        load(ROOT / "config" / "paper_sim.yaml", for_robot=True)
    with pytest.raises(ConfigError, match=r"simulation\.plant: 'paper'"):
        load(BALLOON, ["simulation.plant=paper"], for_robot=True)


def test_run_refuses_the_paper_plant_before_connecting():
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["run", str(BALLOON), "--robot", "127.0.0.1", "--yes",
                     "--set", "simulation.plant=paper"])
    assert code == 2 and len(err.getvalue().strip().splitlines()) == 1, err.getvalue()


def test_updated_cannot_raise_a_limit():
    cfg = load(BALLOON)
    with pytest.raises(ConfigError, match=r"safety\.max_speed: 1 m/s is above the limit"):
        updated(cfg, {"safety.max_speed": 1.0})


MAX_KEYS = [c for c in CEILINGS if c.kind == "max"]


@settings(max_examples=120, deadline=None)
@given(st.sampled_from(CEILINGS), st.floats(0.05, 20.0))
def test_a_value_is_accepted_exactly_when_within_its_ceiling(c, factor):
    """Around each bound: factor x bound is accepted iff it is on the allowed side."""
    value = c.value * factor
    if c.unit in ("periods", "samples", "cycles"):   # integer keys
        value = max(1, round(value))
    # keep the consistency rules out of the way: small set point, approach and retract
    base = ["controller.force_setpoint=5", "trial.approach_speed=0.01",
            "trial.retract_speed=0.01", "trial.contact_threshold=1", "trial.rate_hz=100",
            "sensor.rate_hz=100", "robot.watchdog_hz=20"]
    if c.key == "robot.watchdog_hz":
        base += ["trial.rate_hz=1000", "sensor.rate_hz=1000", "sensor.latency=0"]
    within = value <= c.value if c.kind == "max" else value >= c.value
    if c.key == "robot.stop_deceleration" and value > 10.0:
        within = False  # the schema's own upper bound (ur_rtde's speedStop default)
    if c.key == "robot.watchdog_hz" and value > 500.0:
        within = False  # at most half the control rate
    try:
        cfg = load(BALLOON, base + [f"{c.key}={value!r}"])
    except ConfigError as e:
        assert not within, (c.key, value, str(e))
        assert c.key in str(e)
        return
    assert within, (c.key, value)
    assert math.isclose(getattr(getattr(cfg, c.key.split(".")[0]), c.key.split(".")[1]), value)


# ---------------------------------------------------------------- the cell-limits file
def test_a_cell_file_lowers_a_limit_and_names_itself(tmp_path):
    p = _cell(tmp_path, "max_speed: 0.1\nmax_force: 30\n")
    msg = _refused([], r"safety\.max_speed: 0.25 m/s is above the limit 0.1 m/s \(cell limits "
                   + str(p).replace(".", r"\."), limits=p)
    assert "balloon.yaml" in msg
    cfg = load(BALLOON, ["safety.max_speed=0.1", "safety.max_force=30"], limits=p)
    assert cfg.safety.max_speed == 0.1


def test_a_limit_the_trial_leaves_out_takes_the_cell_value_and_says_so(tmp_path):
    p = _cell(tmp_path, "max_travel: 0.1\nmin_watchdog_hz: 25\n")
    cfg = load(BALLOON, limits=p)  # balloon.yaml sets neither max_travel nor watchdog_hz
    assert cfg.safety.max_travel == 0.1 and cfg.robot.watchdog_hz == 25.0
    rows = {lim.key: lim for lim in limits_in_force(cfg)}
    assert rows["safety.max_travel"].source == f"cell limits {p}"
    assert rows["robot.watchdog_hz"].source == f"cell limits {p}"
    assert rows["safety.max_travel"].bound_source == f"cell limits {p}"
    # a looser cell value leaves the tighter default alone
    p2 = _cell(tmp_path, "max_penetration: 0.09\n")
    assert load(BALLOON, limits=p2).safety.max_penetration == 0.05


def test_a_cell_file_cannot_raise_a_ceiling(tmp_path):
    for text, match in [("max_speed: 1.0\n", r"max_speed: 1.0 m/s is above the code ceiling "
                                             r"0.25 m/s"),
                        ("min_watchdog_hz: 1\n", r"min_watchdog_hz: 1 Hz is below the code "
                                                 r"floor 10 Hz"),
                        ("max_force: .inf\n", r"max_force"),
                        ("max_force: .nan\n", r"max_force"),
                        ("max_force: -5\n", r"max_force"),
                        ("max_force: true\n", r"max_force"),
                        ("top_speed: 0.1\n", r"top_speed: unknown key"),
                        ("", r"file is empty"),
                        ("[1, 2]\n", r"expected a mapping"),
                        ("max_speed: &a 0.1\nmax_force: *a\n", r"aliases"),
                        ("max_speed: 0.1\nmax_speed: 0.2\n", r"duplicate key")]:
        p = _cell(tmp_path, text)
        with pytest.raises(ConfigError, match=match) as e:
            cell_limits(p)
        assert str(p) in str(e.value) and "\n" not in str(e.value)


def test_the_cell_file_is_found_by_option_then_environment_then_default(tmp_path,
                                                                        monkeypatch):
    default = _cell(tmp_path, "max_force: 35\n")
    monkeypatch.setattr(limits_mod, "DEFAULT_LIMITS_PATH", default)
    assert cell_limits().max_force == 35.0 and cell_limits().source == str(default)
    env = tmp_path / "env.yaml"
    env.write_text("max_force: 30\n")
    monkeypatch.setenv(limits_mod.LIMITS_ENV, str(env))
    assert cell_limits().max_force == 30.0
    opt = tmp_path / "opt.yaml"
    opt.write_text("max_force: 25\n")
    assert cell_limits(opt).max_force == 25.0
    # a named file that is missing is an error, not a silent fall back to the ceilings
    monkeypatch.setenv(limits_mod.LIMITS_ENV, str(tmp_path / "missing.yaml"))
    with pytest.raises(ConfigError, match="missing.yaml: file not found"):
        load(BALLOON)


def test_no_cell_file_means_the_code_ceilings():
    cell = cell_limits()
    assert cell.source is None and cell == CellLimits()
    rows = limits_in_force(load(BALLOON))
    assert [r.key for r in rows] == [c.key for c in CEILINGS]
    assert {r.bound_source for r in rows} == {"code ceiling", "code floor"}


def test_limits_in_force_names_each_source(tmp_path):
    p = _cell(tmp_path, "max_penetration: 0.03\n")
    cfg = load(BALLOON, ["safety.max_travel=0.15"], limits=p)
    rows = {r.key: r for r in limits_in_force(cfg)}
    assert (rows["safety.max_speed"].value, rows["safety.max_speed"].source) == \
        (0.25, "trial config balloon")
    assert rows["safety.max_travel"].source == "--set"
    assert rows["safety.max_penetration"].source == f"cell limits {p}"
    assert rows["robot.stop_deceleration"].source == "default"
    assert (rows["safety.max_force"].bound, rows["safety.max_force"].bound_source) == \
        (200.0, "code ceiling")
    text = format_limits(list(rows.values()))
    assert len(text.splitlines()) == len(CEILINGS)
    assert "safety.max_penetration" in text and f"cell limits {p}" in text


@pytest.mark.wire
def test_cli_limits_option_exit_2_one_line(tmp_path):
    p = _cell(tmp_path, "max_force: 30\n")
    argv = [sys.executable, "-m", "semiactive.cli", "check", str(BALLOON), "--limits", str(p)]
    r = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == [
        f"error: {BALLOON}: safety.max_force: 40 N is above the limit 30 N (cell limits {p})"]


cell_values = st.one_of(st.none(), st.booleans(), st.floats(allow_nan=True, allow_infinity=True),
                        st.integers(-(2**70), 2**70), st.text(max_size=8),
                        st.lists(st.floats(), max_size=3))
cell_docs = st.one_of(
    st.dictionaries(st.one_of(st.sampled_from([c.cell_key for c in CEILINGS]),
                              st.text(max_size=10)), cell_values, max_size=5),
    cell_values)


@settings(max_examples=150, deadline=None)
@given(cell_docs)
def test_random_cell_files_give_limits_within_the_ceilings_or_one_line(tmp_path_factory, doc):
    p = tmp_path_factory.mktemp("cell") / "limits.yaml"
    p.write_text(yaml.safe_dump(doc))
    try:
        cell = cell_limits(p)
    except ConfigError as e:
        assert "\n" not in str(e) and str(p) in str(e), str(e)
        return
    for c in CEILINGS:
        bound, source = cell.bound(c)
        assert math.isfinite(bound) and bound > 0
        assert bound <= c.value if c.kind == "max" else bound >= c.value


def test_every_protective_safety_key_has_a_ceiling_or_a_reason():
    """A safety setting that could weaken a protection is bounded in code (and a cell file
    may tighten it); the few without a ceiling say why. A new key fails here until it has
    one or the other."""
    from semiactive.config import SECTIONS
    from semiactive.config.limits import CEILING_BY_KEY, NO_CEILING

    keys = {f"safety.{k}" for k in SECTIONS["safety"].model_fields}
    missing = sorted(k for k in keys if k not in CEILING_BY_KEY and k not in NO_CEILING)
    assert not missing, f"safety keys with neither a ceiling nor a reason: {missing}"
    assert not set(NO_CEILING) - keys   # no stale exemptions


@pytest.mark.parametrize("key,value", [("safety.stale_periods", 1000),
                                       ("safety.invalid_samples", 1000),
                                       ("safety.overrun_cycles", 1000),
                                       ("safety.speed_clamp_cycles", 100000),
                                       ("safety.tcp_force_tolerance", 500.0)])
def test_a_protective_knob_beyond_its_ceiling_is_refused_in_one_line(key, value):
    """The values of the attack on main (issue 'Safety with no way around it') are refused."""
    with pytest.raises(ConfigError, match=key.replace(".", r"\.") + r".*above the limit"):
        load(BALLOON, [f"{key}={value}"])


def test_the_owners_installed_file_binds_whatever_is_named(tmp_path, monkeypatch):
    """The owner's installed file applies whatever --limits or $SEMIACTIVE_LIMITS name: a
    looser file cannot replace it, an empty variable cannot remove it, a stricter one
    tightens it, and each bound names the file it came from."""
    owner = _cell(tmp_path, "max_speed: 0.2\nmax_force: 35\n")
    monkeypatch.setattr(limits_mod, "DEFAULT_LIMITS_PATH", owner)
    loose = tmp_path / "loose.yaml"
    loose.write_text("max_speed: 0.25\n")
    with pytest.raises(ConfigError, match=r"safety\.max_speed \(--set\): 0\.22 m/s is above "
                                          r"the limit 0\.2 m/s \(cell limits .*limits\.yaml\)"):
        load(BALLOON, ["safety.max_speed=0.22"], limits=loose)
    monkeypatch.setenv(limits_mod.LIMITS_ENV, "")
    assert cell_limits().max_speed == 0.2
    monkeypatch.setenv(limits_mod.LIMITS_ENV, str(loose))
    assert cell_limits().max_speed == 0.2
    strict = tmp_path / "strict.yaml"
    strict.write_text("max_force: 20\n")
    both = cell_limits(strict)
    assert (both.max_speed, both.max_force) == (0.2, 20.0)
    assert str(owner) in both.source and str(strict) in both.source
    cfg = load(BALLOON, ["safety.max_speed=0.15", "safety.max_force=18",
                        "controller.force_setpoint=5"], limits=strict)
    rows = {r.key: r for r in limits_in_force(cfg)}
    assert rows["safety.max_force"].bound_source == f"cell limits {strict}"
    assert rows["safety.max_speed"].bound_source == f"cell limits {owner}"
