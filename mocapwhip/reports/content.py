"""The report's content, independent of its rendering: tables of formatted text and figures.

:func:`assemble` turns :class:`~mocapwhip.reports.results.SessionResults` into a
:class:`ReportContent` that :mod:`~mocapwhip.reports.html` and :mod:`~mocapwhip.reports.pdf`
render the same way, so both outputs carry the same numbers. Display units: distances and tip
errors in cm, fit RMSE in mm, speeds in m/s, utilisation in % (SI everywhere else).
"""

from __future__ import annotations

import datetime as _dt
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from .. import __version__
from . import figures as F
from ..criteria import TIP_ERROR_LIMIT_M
from ..whip.params import WhipFile
from .results import SessionResults, TrialResults, session_trial_entry
from .summary import TrialSummary, robot_utilisation, summarize_trial, tip_error_series

__all__ = ["Table", "FigureItem", "Section", "ReportContent", "assemble", "fmt",
           "SUMMARY_COLUMNS"]

NA = "n/a"
#: Where the FR3 limits of the report come from.
FR3_LIMITS_SOURCE = "mocapwhip.robot.fr3"

SUMMARY_COLUMNS = (
    "trial", "strategy", "fit RMSE (mm)", "fit R²", "target x, z (m)", "hit", "min tip dist (cm)",
    "model min tip dist (cm)", "peak handle speed (m/s)", "peak tip speed (m/s)", "model tip error (cm)", "5 cm check",
    "robot export", "max limit use",
)


def fmt(value: Any, spec: str = ".3g", *, scale: float = 1.0) -> str:
    """Format a number for display (``n/a`` for None/NaN)."""
    if value is None:
        return NA
    try:
        v = float(value) * scale
    except (TypeError, ValueError):
        return str(value)
    if not math.isfinite(v):
        return NA
    return format(v, spec)


def _yes_no(v: bool | None, yes: str, no: str) -> str:
    return NA if v is None else (yes if v else no)


@dataclass(frozen=True)
class Table:
    """A table of display strings; ``note`` is printed under it."""

    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    title: str = ""
    note: str = ""


@dataclass(frozen=True)
class FigureItem:
    """A drawn figure with its title and caption; ``key`` is unique in the report.

    ``png`` holds ready-made PNG bytes when the figure comes from elsewhere as an image (the
    HTML embeds them as they are; ``figure`` then shows the same image for the PDF).
    """

    key: str
    title: str
    caption: str
    figure: Figure
    png: bytes | None = None


@dataclass(frozen=True)
class Section:
    """A report section: tables, figures and a list of what is missing for it."""

    id: str
    title: str
    tables: tuple[Table, ...] = ()
    figures: tuple[FigureItem, ...] = ()
    missing: tuple[str, ...] = ()
    text: tuple[str, ...] = ()


@dataclass(frozen=True)
class ReportContent:
    """Everything a report shows, as display strings and figures."""

    title: str
    meta: tuple[tuple[str, str], ...]
    summary: Table
    summaries: tuple[TrialSummary, ...]
    sections: tuple[Section, ...]
    missing: tuple[str, ...] = ()

    @property
    def figures(self) -> list[FigureItem]:
        return [f for s in self.sections for f in s.figures]

    def close(self) -> None:
        """Release the figures' memory (matplotlib keeps none of them globally)."""
        for f in self.figures:
            f.figure.clear()


def _summary_row(s: TrialSummary) -> tuple[str, ...]:
    target = NA if s.target is None else f"{s.target[0]:.3f}, {s.target[1]:.3f}"
    util = NA if not math.isfinite(s.max_utilisation) else (
        f"{100 * s.max_utilisation:.0f} % ({s.max_utilisation_of})" if s.max_utilisation_of
        else f"{100 * s.max_utilisation:.0f} %")
    return (s.name, s.strategy or NA, fmt(s.rmse_m, ".2f", scale=1e3), fmt(s.r2, ".4f"), target,
            _yes_no(s.hit, "hit", "miss"), fmt(s.min_tip_distance_m, ".2f", scale=100),
            fmt(s.model_min_tip_distance_m, ".2f", scale=100),
            fmt(s.peak_handle_speed_mps, ".2f"), fmt(s.peak_tip_speed_mps, ".1f"),
            fmt(s.tip_error_mean_m, ".2f", scale=100), _yes_no(s.passes_5cm, "pass", "FAIL"),
            s.robot_status, util)


def _value_str(v: Any, spec: str) -> str:
    if isinstance(v, (list, tuple)):
        arr = np.asarray(v, float)
        if arr.size and np.allclose(arr, arr[0]):
            return f"{fmt(arr[0], spec)} (all {arr.size})"
        if arr.size:
            return f"{fmt(arr[0], spec)} … {fmt(arr[-1], spec)} ({arr.size} values, base … tip)"
        return NA
    return fmt(v, spec)


_WHIP_ROWS = (("n_links", "links", "", "d"), ("link_length", "link length", "m", ".4g"),
              ("link_mass", "link mass", "kg", ".4g"),
              ("stiffness", "joint stiffness k", "N·m/rad", ".4g"),
              ("damping", "joint damping b", "N·m·s/rad", ".4g"),
              ("gravity", "gravity", "m/s²", ".4g"), ("link_radius", "link radius", "m", ".4g"))


def _whip_tables(whip: WhipFile) -> tuple[Table, ...]:
    ident = whip.identification or {}
    params = whip.params.to_dict()
    stderr = ident.get("stderr") or {}
    rows = []
    for key, label, unit, spec in _WHIP_ROWS:
        if key not in params:
            continue
        v = params[key]
        se = stderr.get(key) if isinstance(stderr, Mapping) else None
        rows.append((label, unit, _value_str(v, spec) if spec != "d" else str(v),
                     NA if se is None else _value_str(se, ".2g")))
    for key, v in params.items():
        if key not in {r[0] for r in _WHIP_ROWS}:
            rows.append((key, "", str(v), NA))
    tables = [Table(("parameter", "unit", "value", "std. error"), tuple(rows),
                    title="Whip model parameters")]
    if ident:
        pooled = [("mean tip error", fmt(ident.get("tip_error_mean_m"), ".2f", scale=100) + " cm"),
                  ("RMS tip error", fmt(ident.get("tip_error_rms_m"), ".2f", scale=100) + " cm"),
                  ("5 cm check (mean < 5 cm)", _yes_no(ident.get("passes_5cm"), "pass", "FAIL"))]
        for k, v in ident.items():
            if k in {"tip_error_mean_m", "tip_error_rms_m", "passes_5cm", "trials", "stderr"}:
                continue
            if isinstance(v, str):
                pooled.append((k, v))
            elif isinstance(v, bool):
                pooled.append((k, "yes" if v else "no"))
            elif isinstance(v, (int, float)) and k.endswith("_m"):
                pooled.append((k[:-2].replace("_", " "), fmt(v, ".2f", scale=100) + " cm"))
            elif isinstance(v, (int, float)):
                pooled.append((k.replace("_", " "), fmt(v, ".4g")))
        tables.append(Table(("identification (pooled)", "value"), tuple(pooled),
                            title="Identification",
                            note="Tip error against the recorded (raw) tip samples in the motion "
                                 "plane; missing samples excluded."))
        trials = [e for e in ident.get("trials", []) or [] if isinstance(e, Mapping)]
        if trials:
            trows = tuple((str(e.get("trial", e.get("name", "?"))),
                           fmt(e.get("tip_error_mean_m"), ".2f", scale=100),
                           fmt(e.get("tip_error_rms_m"), ".2f", scale=100),
                           fmt(e.get("tip_error_max_m"), ".2f", scale=100),
                           _yes_no(e.get("passes_5cm") if isinstance(e.get("passes_5cm"), bool)
                                   else None, "pass", "FAIL")) for e in trials)
            tables.append(Table(("trial", "mean (cm)", "RMS (cm)", "max (cm)", "5 cm check"), trows,
                                title="Identification per trial"))
    else:
        tables.append(Table(("identification",), (("not identified: WHIP.json has no "
                                                     "identification block",),)))
    return tuple(tables)


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "-", name).strip("-") or "trial"


def _draw(items: list[FigureItem], missing: list[str], key: str, title: str, caption: str,
          build: Callable[[], Figure]) -> None:
    try:
        fig = build()
    except Exception as exc:  # a figure that cannot be drawn is reported, not fatal
        missing.append(f"{title}: could not be drawn ({exc.__class__.__name__}: {exc})")
        return
    items.append(FigureItem(key=key, title=title, caption=caption, figure=fig))


def _fit_table(tr: TrialResults) -> Table | None:
    if tr.fit is None:
        return None
    rows = []
    for name in ("strike", "prepare_strike"):
        mf = tr.fit.fits().get(name)
        if mf is None:
            continue
        params = ", ".join(
            f"{k}={fmt(v, '.3f')}" + (f"±{fmt(mf.stderr[k], '.2g')}" if k in mf.stderr
                                       and math.isfinite(mf.stderr[k]) else "")
            for k, v in mf.params.items())
        rows.append((name + (" (chosen)" if name == tr.fit.model else ""),
                     fmt(mf.rmse_m, ".2f", scale=1e3), fmt(mf.r2, ".4f"), fmt(mf.bic, ".1f"),
                     params))
    return Table(("model", "RMSE (mm)", "R²", "BIC", "parameters (m, s, overlap %) ± std. error"),
                 tuple(rows), title="Handle fits",
                 note=f"movement onset t0 = {fmt(tr.fit.t0, '.3f')} s")


def _robot_table(tr: TrialResults) -> Table | None:
    if tr.robot is None:
        return None
    util = tr.robot.utilisation()
    src = "ROBOT.json"
    if not util:
        util = robot_utilisation(tr.robot)
        src = f"computed from ROBOT.csv ({FR3_LIMITS_SOURCE})"
    rows = tuple((limit, *(fmt(v, ".0f", scale=100) for v in np.asarray(vals, float)))
                 for limit, vals in util.items() if np.asarray(vals).size == 7)
    other = "; ".join(f"{limit} {fmt(np.max(np.asarray(vals, float)), '.0f', scale=100)} %"
                      for limit, vals in util.items() if np.asarray(vals).size != 7)
    meta = tr.robot.meta
    facts = []
    for key, label in (("anchor", "anchor (m)"), ("scale", "scale"), ("tool_offset_m", "tool offset (m)"),
                       ("strategy_start_s", "strategy starts (s)"), ("time_scale", "time scale")):
        if key in meta:
            v = meta[key]
            facts.append(f"{label}: " + (", ".join(fmt(x, '.3f') for x in v)
                                         if isinstance(v, (list, tuple)) else fmt(v, ".3f")))
    return Table(("limit use (%)", *(f"J{i}" for i in range(1, 8))), rows,
                 title="Robot limit utilisation (max |value| / limit)",
                 note=f"source: {src}. " + (f"Cartesian/other limits: {other}. " if other else "")
                      + "; ".join(facts))


def _trial_section(tr: TrialResults, summary: TrialSummary) -> Section:
    figs: list[FigureItem] = []
    missing = list(tr.problems)
    slug = _slug(tr.name)
    tables = [Table(tuple(SUMMARY_COLUMNS[1:]), (_summary_row(summary)[1:],), title="Summary")]
    if (ft := _fit_table(tr)) is not None:
        tables.append(ft)
    if (rt := _robot_table(tr)) is not None:
        tables.append(rt)
    if tr.trial is not None:
        _draw(figs, missing, f"{slug}-coverage", "Marker coverage",
              "Top: per marker and frame, recorded samples, gaps filled by the smoother and "
              "samples left missing. Bottom: the tip marker's recorded and smoothed motion-plane "
              "coordinates, filled gaps shaded.", lambda: F.coverage_figure(tr.trial))
    if tr.trial is not None or tr.fit is not None:
        has_handle = True
        if tr.trial is not None:
            try:
                tr.trial.marker_index("handle")
            except (ValueError, KeyError):
                has_handle = False
                missing.append("no handle marker in the trial: handle path not drawn")
        if has_handle:
            _draw(figs, missing, f"{slug}-handle", "Handle path and minimum-jerk fits",
                  "Left: the handle path in the motion plane, recorded and smoothed, with both "
                  "fitted minimum-jerk models. Right: handle speed over time, recorded and fitted.",
                  lambda: F.handle_figure(tr.trial if has_handle else None, tr.fit))
    if tr.trial is not None and tr.sim is not None:
        series = tip_error_series(tr)
        if series is None:
            missing.append("no tip marker in the trial: simulated tip not compared")
        else:
            if series[1].size == 0:
                missing.append(
                    f"the simulation ({tr.sim.t[0]:.3f}-{tr.sim.t[-1]:.3f} s) has no recorded tip "
                    f"sample in its span (trial {tr.trial.time[0]:.3f}-{tr.trial.time[-1]:.3f} s):"
                    " tip error not computed")
            _draw(figs, missing, f"{slug}-tip", "Recorded vs simulated tip",
                  "Left: recorded tip samples and the simulated tip of the identified whip driven "
                  "like this trial. Right: distance between them over time (recorded samples "
                  "only) against the 5 cm line.", lambda: F.tip_figure(tr))
    if tr.robot is not None and tr.robot.has_trajectory:
        _draw(figs, missing, f"{slug}-robot", "FR3 joint trajectories",
              f"Exported joint positions and velocities against the FR3 limits ({FR3_LIMITS_SOURCE}); "
              "the dotted vertical line marks the start of the strategy.",
              lambda: F.robot_figure(tr.robot))
    elif tr.robot is not None:
        missing.append("robot export refused: no joint trajectory (ROBOT.csv) to draw")
    return Section(id=f"trial-{slug}", title=f"Trial {tr.name}", tables=tuple(tables),
                   figures=tuple(figs), missing=tuple(missing))


def _planning_hitmap(df: Any) -> tuple[Figure, bytes] | None:
    """The planning module's own hit-map figure (PNG) and a Figure showing it.

    :func:`mocapwhip.planning.hitmap.plot_hitmap` writes a file; it is drawn into a temporary
    folder and read back. ``None`` when it cannot draw this table (the report then draws its
    own :func:`~mocapwhip.reports.figures.hitmap_figure` and
    :func:`~mocapwhip.reports.figures.effort_figure`).
    """
    import tempfile
    from pathlib import Path

    from ..planning.hitmap import plot_hitmap

    try:
        with tempfile.TemporaryDirectory() as tmp:
            path = plot_hitmap(df, Path(tmp) / "hitmap.png")
            png = Path(path).read_bytes()
    except Exception:
        return None
    import io

    import matplotlib.image as mpimg

    img = mpimg.imread(io.BytesIO(png), format="png")
    h, w = img.shape[:2]
    dpi = 120.0
    fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.imshow(img, interpolation="antialiased")
    ax.set_axis_off()
    return fig, png


def _hitmap_section(res: SessionResults) -> Section:
    if res.hitmap is None:
        return Section(id="hitmap", title="Hit map and effort maps",
                       missing=("no hit map computed (hitmap/hitmap.parquet absent)",))
    df = res.hitmap
    figs: list[FigureItem] = []
    missing: list[str] = []
    planning = _planning_hitmap(df)
    if planning is not None:
        fig, png = planning
        figs.append(FigureItem(
            key="hitmap", title="Hit map (A) and effort maps (B, C)", figure=fig, png=png,
            caption="As the planning module draws it (mocapwhip.planning.hitmap.plot_hitmap). "
                    "A: targets hit by both strategies, only by preparing and striking, only by "
                    "striking, or by neither (hit: minimum tip-target distance below 1 cm). "
                    "B, C: control effort (handle force RMS) per strategy, masked to the targets "
                    "both strategies hit, on one colour scale."))
    else:
        _draw(figs, missing, "hitmap", "Hit map",
              "Targets hit by both strategies, only by preparing and striking, only by striking, "
              "or by neither (hit: minimum tip-target distance below 1 cm).",
              lambda: F.hitmap_figure(df))
        if "lambda_rms_N" in df.columns or "J_effort" in df.columns:
            _draw(figs, missing, "effort", "Effort maps",
                  "Control effort per strategy (handle force RMS, or J_effort = sum of squared "
                  "handle force), masked to the targets both strategies hit; one colour scale.",
                  lambda: F.effort_figure(df))
        else:
            missing.append("hitmap.parquet has no lambda_rms_N or J_effort column: effort maps "
                           "not drawn")
    strat = df["strategy"].astype(str).str.replace("-", "_")
    eff_key = "lambda_rms_N" if "lambda_rms_N" in df.columns else (
        "J_effort" if "J_effort" in df.columns else None)
    eff_unit = "N" if eff_key == "lambda_rms_N" else "N²"
    rows = []
    for s in ("strike", "prepare_strike"):
        sel = df[strat == s]
        hits = sel[sel["hit"].astype(bool)]
        far = fmt(hits["target_x"].max(), ".3f") if len(hits) else NA
        high = fmt(hits["target_z"].max(), ".3f") if len(hits) else NA
        eff = fmt(hits[eff_key].median(), ".4g") if len(hits) and eff_key else NA
        rows.append((s, str(len(sel)), str(len(hits)), far, high, eff))
    text = []
    if eff_key is not None:
        wide = F._per_target(df)
        both = wide["hit_strike"] & wide["hit_prepare_strike"]
        a, b = f"{eff_key}_prepare_strike", f"{eff_key}_strike"
        if both.any() and a in wide and b in wide:
            less = int((wide.loc[both, a] < wide.loc[both, b]).sum())
            ratio = float(np.median(wide.loc[both, a].to_numpy(float)
                                    / wide.loc[both, b].to_numpy(float)))
            text.append(f"Targets hit by both strategies: {int(both.sum())}; preparing and "
                        f"striking needs less effort ({eff_key}) on {less} of them; median "
                        f"effort ratio (preparing and striking / striking only) {ratio:.5g}.")
        else:
            text.append("No target is hit by both strategies: effort cannot be compared.")
    return Section(id="hitmap", title="Hit map and effort maps", text=tuple(text),
                   tables=(Table(("strategy", "targets", "hits", "farthest hit x (m)",
                                  "highest hit z (m)",
                                  f"median {eff_key or 'effort'} of hits ({eff_unit})"),
                                 tuple(rows), title="Hit map counts"),),
                   figures=tuple(figs), missing=tuple(missing))


def assemble(res: SessionResults) -> ReportContent:
    """Build the report content of a loaded results folder (draws every figure)."""
    summaries = tuple(summarize_trial(tr, whip=res.whip,
                                      session_entry=session_trial_entry(res.session, tr.name))
                      for tr in res.trials)
    summary = Table(SUMMARY_COLUMNS, tuple(_summary_row(s) for s in summaries),
                    note=("Hit: minimum distance of the recorded (smoothed) tip to the target below 1 cm; "
                          "model min tip dist: the same for the simulated tip. "
                          f"Model tip error: mean distance between simulated and recorded tip; "
                          f"5 cm check: below {100 * TIP_ERROR_LIMIT_M:.0f} cm. Max limit use: "
                          "largest max |value| / limit over joints and limits."))
    sections: list[Section] = []
    if res.whip is not None:
        sections.append(Section(id="whip", title="Identified whip", tables=_whip_tables(res.whip)))
    else:
        sections.append(Section(id="whip", title="Identified whip",
                                missing=("no whip.json: whip parameters unknown",)))
    sections.append(_hitmap_section(res))
    for tr, s in zip(res.trials, summaries, strict=True):
        sections.append(_trial_section(tr, s))
    now = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    meta = [("results folder", str(res.root)), ("trials", str(len(res.trials))),
            ("generated", now), ("mocapwhip", __version__), ("FR3 limits", FR3_LIMITS_SOURCE)]
    for key in ("description", "input", "subject", "date"):
        if isinstance(res.session.get(key), (str, int, float)):
            meta.append((key, str(res.session[key])))
    return ReportContent(title=f"mocapwhip session report: {res.name}", meta=tuple(meta),
                         summary=summary, summaries=summaries, sections=tuple(sections),
                         missing=tuple(res.problems))


def all_missing(content: ReportContent) -> list[str]:
    """Every 'missing' note of the report, prefixed by its section."""
    out = list(content.missing)
    for s in content.sections:
        out.extend(f"{s.title}: {m}" for m in s.missing)
    return out


def table_cells(tables: Sequence[Table]) -> list[str]:
    """All cells of some tables (for tests and text checks)."""
    return [c for t in tables for r in t.rows for c in r]

