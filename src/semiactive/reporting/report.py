"""Side-by-side comparison of trial folders: a metrics table and an overlay figure.

``compare`` reads each folder's ``summary.json`` (and, for the gains and environment, its
``trial.json`` sidecar when present) and formats one column per trial as a padded markdown
table (readable on a terminal, valid markdown). ``overlay_figure`` draws the force and
position curves of the trials aligned at first contact (the paper's Fig. 10 comparison).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from semiactive.trial.files import write_text_atomic
from semiactive.trial.recorder import read_csv, read_json_object, read_summary

#: the trial.csv columns the overlay reads
OVERLAY_COLUMNS = ("timestamp", "phase", "s", "x", "F", "F_d")
METRICS = ("mode", "stop_reason", "contact_time_s", "peak_force_N", "overshoot_pct",
           "settling_time_s", "contact_losses", "final_force_N", "k_e_estimate",
           "b_e_estimate", "samples", "slide_time_s", "slide_length_m",
           "slide_force_rms_err_N", "slide_force_max_err_N", "slide_contact_losses",
           "slide_path_rms_err_m", "slide_path_max_err_m", "loop.rate_hz", "loop.period_ms_p50",
           "loop.period_ms_p99", "loop.overruns", "loop.step_us_p50", "loop.step_us_p99")
CONFIG_KEYS = (("controller", "lambda"), ("controller", "bf"), ("controller", "bv_max"),
               ("controller", "force_setpoint"), ("environment", "model"),
               ("environment", "stiffness"))
#: trial.json keys that identify a trial, shown first (``trial.NAME``) when present
IDENTITY_KEYS = ("config_name", "trial_id", "started_at")


def check_dir(d: str | Path, need_csv: bool = True) -> Path:
    """The folder as a Path; ValueError (one line) without summary.json / trial.csv."""
    p = Path(d)
    if not p.is_dir():
        raise ValueError(f"{d}: not a trial folder")
    if not (p / "summary.json").is_file():
        raise ValueError(f"{d}: no summary.json in this folder")
    if need_csv and not (p / "trial.csv").is_file():
        raise ValueError(f"{d}: no trial.csv in this folder")
    return p


def collect(dirs) -> list[dict]:
    """One flat dict per folder: the summary.json metrics (``loop.*`` flattened) and the
    identity and config keys of trial.json (``trial.config_name``, ``controller.lambda``, ...;
    absent if no sidecar)."""
    out = []
    for d in dirs:
        p = check_dir(d, need_csv=False)
        s = read_summary(p / "summary.json")
        row: dict = {k: v for k, v in s.items() if k != "loop"}
        for k, v in (s.get("loop") or {}).items():
            row[f"loop.{k}"] = v
        side = p / "trial.json"
        if side.is_file():
            meta = read_json_object(side)
            for key in IDENTITY_KEYS:
                if isinstance(meta.get(key), (str, int)) and not isinstance(meta[key], bool):
                    row[f"trial.{key}"] = meta[key]
            cfg = meta.get("config") or {}
            if not isinstance(cfg, dict):
                cfg = {}
            for sec, key in CONFIG_KEYS:
                if isinstance(cfg.get(sec), dict) and key in cfg[sec]:
                    row[f"{sec}.{key}"] = cfg[sec][key]
        out.append(row)
    return out


def fmt(v) -> str:
    """A table cell: '-' for missing, 6 significant digits for floats."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else f"{v:.6g}"
    return str(v)


def _labels(dirs) -> list[str]:
    names = [Path(d).name or str(d) for d in dirs]
    return names if len(set(names)) == len(names) else [str(d) for d in dirs]


def compare(dirs) -> str:
    """The metrics of the trial folders side by side (a padded markdown table). Raises
    ValueError (one line) for a folder without a valid summary.json."""
    rows = collect(dirs)
    labels = _labels(dirs)
    keys = [f"trial.{k}" for k in IDENTITY_KEYS if any(f"trial.{k}" in r for r in rows)]
    keys += [f"{s}.{k}" for s, k in CONFIG_KEYS if any(f"{s}.{k}" in r for r in rows)]
    keys += [k for k in METRICS if any(k in r for r in rows)]
    keys += sorted({k for r in rows for k in r} - set(keys))
    table = [["metric"] + labels] + [[k] + [fmt(r.get(k)) for r in rows] for k in keys]
    widths = [max(len(line[i]) for line in table) for i in range(len(table[0]))]

    def line(cells):
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths)) + " |"

    return "\n".join([line(table[0]), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
                     + [line(r) for r in table[1:]])


def overlay_data(dirs, notes: list[str] | None = None) -> list[dict]:
    """Per folder: t_rel (time from first contact [s]), F [N], x_mm (TCP from the detected
    surface [mm]), F_d, label. A trial without contact is aligned at its first row. The files
    are read strictly (TrialFileError, one line); remarks (a skipped torn last line) go to
    ``notes``."""
    out = []
    rows = collect(dirs)
    for d, lab, r in zip(dirs, _labels(dirs), rows):
        p = check_dir(d)
        cols = read_csv(p / "trial.csv", OVERLAY_COLUMNS, strict=True, require=OVERLAY_COLUMNS,
                        notes=notes)
        t = cols["timestamp"]
        hold = np.flatnonzero(cols["phase"] == 2)
        t0 = float(t[hold[0]]) if hold.size else (float(t[0]) if t.size else 0.0)
        surf = (cols["s"] - cols["x"])
        surf = surf[np.isfinite(surf)]
        s0 = float(surf[0]) if surf.size else 0.0
        gains = ", ".join(f"{k.split('.')[1]}={fmt(r[k])}" for k in
                          ("controller.lambda", "controller.bf", "controller.bv_max") if k in r)
        fds = cols["F_d"][np.isfinite(cols["F_d"])]
        fd = float(fds[0]) if fds.size else math.nan
        label = f"{lab} ({gains})" if gains else lab
        if not hold.size:  # nothing to align on: say so instead of faking a contact
            label += " (no contact; from its start)"
        out.append({"label": label, "t_rel": t - t0,
                    "F": cols["F"], "x_mm": (cols["s"] - s0) * 1e3, "F_d": fd})
    return out


def overlay_figure(dirs, path: str | Path, window: tuple[float, float] = (-0.5, 3.0),
                   notes: list[str] | None = None) -> list:
    """Force and position of the trials against time from first contact, ``window`` [s];
    written to ``path`` (PNG). Returns :func:`overlay_data`."""
    data = overlay_data(dirs, notes)
    draw_overlay(data, path, window)
    return data


def draw_overlay(data: list[dict], path: str | Path,
                 window: tuple[float, float] = (-0.5, 3.0), subtitle: str = "") -> None:
    """Draw :func:`overlay_data` to ``path`` (PNG); ``subtitle`` under the title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    fds = set()
    for d in data:
        sel = (d["t_rel"] >= window[0]) & (d["t_rel"] <= window[1])
        a1.plot(d["t_rel"][sel], d["F"][sel], label=d["label"])
        a2.plot(d["t_rel"][sel], d["x_mm"][sel], label=d["label"])
        if math.isfinite(d["F_d"]):
            fds.add(d["F_d"])
    for fd in sorted(fds):
        a1.axhline(fd, color="k", ls="--", lw=0.8, label=f"F_d = {fd:g} N")
    for a in (a1, a2):
        a.axvline(0.0, color="0.3", lw=0.8, ls=":")
    a1.set_ylabel("contact force [N]")
    a2.set_ylabel("position from detected surface [mm]")
    a2.set_xlabel("time from first contact [s]")
    a1.legend(fontsize=8)
    a2.legend(fontsize=8)
    a1.set_title("trials aligned at first contact" + (f"\n{subtitle}" if subtitle else ""),
                  fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def report_paths(dirs: list[str], out: str | None = None) -> tuple[Path, Path]:
    """(report.md, report.png): ``out`` a .md/.markdown/.txt file (the png beside it, same
    stem), else a folder; default the first trial folder."""
    if out is None:
        return Path(dirs[0]) / "report.md", Path(dirs[0]) / "report.png"
    o = Path(out)
    if o.suffix.lower() in (".md", ".markdown", ".txt"):
        return o, o.with_suffix(".png")
    return o / "report.md", o / "report.png"


def cli_report(dirs: list[str], out: str | None = None, force: bool = False,
               warn=None) -> int:
    """``semiactive report DIR [DIR...] [--out FILE] [--force]``: prints the table, writes
    report.md and report.png (:func:`report_paths`). An earlier report is never overwritten
    unless ``force``. ValueError (one line) for a missing or malformed summary.json,
    trial.json or trial.csv, or an existing report; ``warn(line)`` receives remarks."""
    from datetime import datetime, timezone

    from semiactive import __version__

    if not dirs:
        raise ValueError("report: give at least one trial folder")
    for d in dirs:
        check_dir(d)
    md, png = report_paths(dirs, out)
    if not force:
        for f in (md, png):
            if f.exists():
                raise ValueError(f"{f}: an earlier report is there; give another --out or "
                                 "--force to replace it")
    for f in (md, png):
        if f.exists() and not f.is_file():
            raise ValueError(f"{f}: exists and is not a file")
    notes: list[str] = []
    stamp = datetime.now(timezone.utc).astimezone().isoformat(timespec="seconds")
    made = f"made {stamp} by semiactive {__version__}"
    data = overlay_data(dirs, notes)  # every file is read and checked before anything is written
    text = compare(dirs)
    md.parent.mkdir(parents=True, exist_ok=True)
    labels = _labels(dirs)
    body = ("# Trial comparison\n\n" + f"{made}\n\n"
            + "\n".join(f"- `{lab}`: {d}" for lab, d in zip(labels, dirs)) + "\n\n"
            + text + "\n\n" + f"![overlay]({png.name})\n")
    draw_overlay(data, png, subtitle=made)
    write_text_atomic(md, body)
    for n in dict.fromkeys(notes):
        (warn or (lambda line: None))(f"warning: {n}")
    print(text)
    print(md)
    print(png)
    return 0
