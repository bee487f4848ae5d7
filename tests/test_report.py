"""semiactive report: metrics table equal to the trials' summary.json, overlay figure."""

import json

import numpy as np
import pytest

from semiactive.cli import write_sim_trial
from semiactive.config import load
from semiactive.reporting.report import (
    cli_report,
    collect,
    compare,
    fmt,
    overlay_data,
    overlay_figure,
)
from semiactive.worlds.sim import simulate


@pytest.fixture(scope="module")
def trials(tmp_path_factory):
    root = tmp_path_factory.mktemp("trials")
    out = []
    for name, over in (("paper", []), ("bf500", ["controller.lambda=0", "controller.bf=500"])):
        cfg = load("config/balloon_fixed.yaml", ["trial.duration=2"] + over)
        d = root / name
        write_sim_trial(cfg, simulate(cfg), d, plot=False)
        out.append(d)
    return out


def _parse(text):
    lines = text.splitlines()
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    rows = {}
    for ln in lines[2:]:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        rows[cells[0]] = cells[1:]
    return header, rows


@pytest.mark.wire
def test_report_metrics_equal_summary_json(trials, tmp_path):
    text = compare(trials)
    header, rows = _parse(text)
    assert header[1:] == [d.name for d in trials]
    for j, d in enumerate(trials):
        s = json.loads((d / "summary.json").read_text())
        for key in ("peak_force_N", "overshoot_pct", "settling_time_s", "contact_time_s",
                    "final_force_N", "k_e_estimate", "contact_losses", "samples"):
            assert rows[key][j] == fmt(s[key])
            assert float(rows[key][j]) == pytest.approx(s[key], rel=1e-5)
        assert rows["stop_reason"][j] == s["stop_reason"]
        assert rows["loop.step_us_p50"][j] == fmt(s["loop"]["step_us_p50"])
        assert collect([d])[0]["overshoot_pct"] == s["overshoot_pct"]
    assert rows["controller.lambda"] == ["900000", "0"]
    assert rows["trial.config_name"] == ["balloon_fixed", "balloon_fixed"]  # from trial.json
    assert list(rows)[0] == "trial.config_name"  # identity first


@pytest.mark.wire
def test_overlay_aligned_at_first_contact(trials, tmp_path):
    data = overlay_figure(trials, tmp_path / "o.png")
    assert (tmp_path / "o.png").is_file()
    for d, item in zip(trials, data):
        s = json.loads((d / "summary.json").read_text())
        i0 = int(np.argmin(np.abs(item["t_rel"])))
        assert abs(item["t_rel"][i0]) < 1e-12
        assert item["F"][i0] >= 1.0          # the contact threshold
        assert item["F"].max() == pytest.approx(s["peak_force_N"])
    assert "lambda=900000" in data[0]["label"] and "bf=500" in data[1]["label"]


def test_cli_report_writes_md_and_png(trials, tmp_path, capsys):
    from datetime import datetime

    assert cli_report([str(d) for d in trials], None) == 0
    md = trials[0] / "report.md"
    assert md.is_file() and (trials[0] / "report.png").is_file()
    out = capsys.readouterr().out
    assert "overshoot_pct" in out
    table = out.split("\n" + str(md))[0].strip()
    body = md.read_text()
    assert body.count(table) == 1 and "![overlay](report.png)" in body
    made = body.splitlines()[2]  # "made <ISO 8601 with zone> by semiactive <version>"
    stamp = made.split()[1]
    assert made.startswith("made ") and datetime.fromisoformat(stamp).tzinfo is not None
    assert cli_report([str(d) for d in trials], str(tmp_path / "cmp.md")) == 0
    assert (tmp_path / "cmp.md").is_file() and (tmp_path / "cmp.png").is_file()
    (trials[0] / "report.md").unlink()
    (trials[0] / "report.png").unlink()


def test_an_earlier_report_is_never_overwritten_without_force(trials, tmp_path, capsys):
    folder = tmp_path / "r"
    md, png = folder / "report.md", folder / "report.png"
    assert cli_report([str(trials[0])], str(folder)) == 0
    first_md, first_png = md.read_bytes(), png.read_bytes()
    with pytest.raises(ValueError, match="an earlier report is there") as e:
        cli_report([str(d) for d in trials], str(folder))
    assert str(md) in str(e.value) and "\n" not in str(e.value)
    assert md.read_bytes() == first_md and png.read_bytes() == first_png
    md.unlink()  # the figure alone is an earlier report too
    with pytest.raises(ValueError, match=f"{png}: an earlier report is there"):
        cli_report([str(d) for d in trials], str(folder))
    assert png.read_bytes() == first_png and not md.exists()
    assert cli_report([str(d) for d in trials], str(folder), force=True) == 0
    assert trials[1].name in md.read_text() and png.read_bytes() != first_png
    capsys.readouterr()


def test_cli_report_rejects_folder_without_files(trials, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="no summary.json") as e:
        cli_report([str(trials[0]), str(empty)], None)
    assert "\n" not in str(e.value)
    (empty / "summary.json").write_text("{}")
    with pytest.raises(ValueError, match="no trial.csv"):
        cli_report([str(empty)], None)


@pytest.mark.wire
def test_overlay_says_when_a_trial_had_no_contact(tmp_path):
    cfg = load("config/balloon.yaml", ["trial.max_approach_time=0.3"])  # stops before contact
    d = tmp_path / "nocontact"
    write_sim_trial(cfg, simulate(cfg), d, plot=False)
    (item,) = overlay_data([d])
    assert item["label"].endswith("(no contact; from its start)")
    assert item["t_rel"][0] == 0.0
