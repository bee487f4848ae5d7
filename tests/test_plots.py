"""Trial figures: the data behind plot_trial for simulated trials (not pixels)."""

import numpy as np

from semiactive.config import load
from semiactive.reporting.plots import plot_trial
from semiactive.trial.metrics import trial_metrics
from semiactive.worlds.sim import simulate


def _trial(overrides=()):
    cfg = load("config/balloon_fixed.yaml", ["trial.duration=2"] + list(overrides))
    cols = simulate(cfg).columns()
    return cfg, cols


def test_plot_trial_series_of_a_simulated_trial(tmp_path):
    cfg, cols = _trial()
    png = tmp_path / "trial.png"
    d = plot_trial(cols, cfg.controller.force_setpoint, png, title="balloon")
    assert png.is_file() and png.stat().st_size > 10_000
    m = trial_metrics(cols, cfg.controller.force_setpoint)
    hold = cols["phase"] == 2
    np.testing.assert_allclose(d["t"], cols["timestamp"] - cols["timestamp"][0])
    np.testing.assert_array_equal(d["F"], cols["F"])
    assert np.all(d["F_d"] == 10.0)
    np.testing.assert_allclose(d["band_hi"] - d["band_lo"], 1.0)
    # x_fd and the estimates only during the hold, in mm / N/m
    np.testing.assert_allclose(d["x_fd_mm"][hold], cols["x_fd"][hold] * 1e3)
    assert np.all(np.isnan(d["x_fd_mm"][~hold]))
    np.testing.assert_array_equal(d["k_hat"][hold], cols["k_hat"][hold])
    # x_d where position control runs (the approach), position relative to the surface
    approach = cols["phase"] == 1
    assert np.all(np.isfinite(d["x_d_mm"][approach]))
    i = np.flatnonzero(hold)[-1]
    assert abs(d["pos_mm"][i] - cols["x"][i] * 1e3) < 1e-9
    # markers: first contact at the metrics' contact time, no losses, phases in order
    assert d["first_contact_t"].size == 1
    assert abs(d["first_contact_t"][0] - m["contact_time_s"]) < 1e-12
    assert d["loss_t"].size == m["contact_losses"] == 0
    # zeroing, approach, contact, retract, done: the simulator runs phase 0 as a robot does
    assert [int(p) for p in d["phase_spans"][:, 0]] == [0, 1, 2, 3, 4]
    assert np.all(np.diff(d["phase_spans"][:, 1]) > 0)
    # shaded without gaps, and every phase (also the one-row "done") has a visible width
    np.testing.assert_array_equal(d["phase_spans"][1:, 1], d["phase_spans"][:-1, 2])
    assert np.all(d["phase_spans"][:, 2] > d["phase_spans"][:, 1])


def test_plot_trial_marks_every_contact_loss(tmp_path):
    # the shipped balloon gains bounce on a wall six times as stiff (check's margin is x2)
    cfg, cols = _trial(["environment.stiffness=3000"])
    d = plot_trial(cols, cfg.controller.force_setpoint, tmp_path / "t.png")
    m = trial_metrics(cols, cfg.controller.force_setpoint)
    assert m["contact_losses"] > 0
    assert d["loss_t"].size == m["contact_losses"]
    # during a loss position control is back: the reference is drawn there
    lost = (cols["phase"] == 2) & (cols["in_contact"] < 0.5)
    assert np.all(np.isfinite(d["x_d_mm"][lost]))


def test_figure_without_contact(tmp_path):
    cfg = load("config/balloon_fixed.yaml", ["trial.max_approach_time=0.3"])
    cols = simulate(cfg).columns()
    d = plot_trial(cols, cfg.controller.force_setpoint, tmp_path / "t.png")
    assert d["first_contact_t"].size == 0 and np.isnan(d["surface_s"])


def _legend_entries(fig):
    """(label, handle) of every legend of the figure."""
    out = []
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is not None:
            out += list(zip([t.get_text() for t in leg.get_texts()], leg.legend_handles))
    return out


def _visible(handle) -> bool:
    """A legend swatch a reader can see on white paper: a drawn line or marker, or a patch
    whose fill (blended with white by its alpha) or edge differs from white."""
    from matplotlib.colors import to_rgba
    from matplotlib.lines import Line2D

    if isinstance(handle, Line2D):
        drawn = handle.get_linestyle() not in ("None", "none", "", " ")
        return (drawn and handle.get_linewidth() > 0) or handle.get_marker() not in (None, "None")
    r, g, b, a = to_rgba(handle.get_facecolor())
    fill = a * (1.0 - min(r, g, b))  # darkest channel's distance from white after blending
    er, eg, eb, ea = to_rgba(handle.get_edgecolor())
    edge = ea * (1.0 - min(er, eg, eb)) if handle.get_linewidth() > 0 else 0.0
    return fill > 0.08 or edge > 0.3


def test_every_legend_entry_is_visible_and_titled_from_trial_json():
    import matplotlib.pyplot as plt

    from semiactive.reporting.plots import trial_figure

    cfg = load("config/balloon_fixed.yaml", ["trial.duration=1", "trial.retract=false"])
    cols = simulate(cfg).columns()
    meta = {"config_name": "balloon", "started_at": "2026-12-15T02:31:53.123+00:00",
            "trial_id": "20261215-023153-balloon"}
    fig, _ = trial_figure(cols, cfg.controller.force_setpoint, "simulate", meta)
    entries = _legend_entries(fig)
    labels = [lab for lab, _ in entries]
    assert {"phase: approach", "phase: contact", "phase: done"} <= set(labels)
    for lab, h in entries:
        assert _visible(h), f"legend entry {lab!r} has an invisible swatch"
    assert fig.axes[0].get_title() == ("balloon \u00b7 2026-12-15 02:31:53 UTC \u00b7 trial "
                                       "20261215-023153-balloon\nsimulate")
    plt.close(fig)


def test_a_trial_without_contact_draws_only_what_happened():
    import matplotlib.pyplot as plt

    from semiactive.reporting.plots import trial_figure

    cfg = load("config/balloon_fixed.yaml", ["trial.max_approach_time=0.3"])  # stops before contact
    cols = simulate(cfg).columns()
    fig, d = trial_figure(cols, cfg.controller.force_setpoint)
    labels = [lab for lab, _ in _legend_entries(fig)]
    assert len(fig.axes) == 2  # no estimates panel: nothing was estimated
    assert not any("surface" in lab and "no surface" not in lab for lab in labels)
    assert "TCP travel from start (no surface detected)" in labels
    assert "first contact" not in labels and "x_fd = F_d / k_hat" not in labels
    assert "phase: contact" not in labels
    assert {lab for lab in labels if lab.startswith("phase: ")} == {
        f"phase: {n}" for n in ("zero", "approach", "stopped")}
    assert fig.axes[0].get_title() == ""
    plt.close(fig)


def test_figure_title_falls_back_gracefully():
    from semiactive.reporting.plots import figure_title

    assert figure_title(None, "run on 127.0.0.1") == "run on 127.0.0.1"
    assert figure_title({}, "") == ""
    assert figure_title({"config_name": "plate", "started_at": "not a date"}) == (
        "plate \u00b7 not a date")
    assert figure_title({"started_at": "2026-12-15T03:00:00+01:00", "trial_id": 7}) == (
        "2026-12-15 03:00:00 UTC+01:00 \u00b7 trial 7")
    assert figure_title({"config_name": ["not", "text"], "trial_id": True}, "x") == "x"
