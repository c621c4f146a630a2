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
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from .. import __version__
from . import figures as F
from . import panels as P
from ..criteria import TIP_ERROR_LIMIT_M
from ..whip.params import WhipFile
from ..robot.executed import tracking_error
from .results import SessionResults, TrialResults, session_captures, session_trial_entry
from .summary import TrialSummary, robot_utilisation, summarize_trial, tip_error_series

__all__ = ["Table", "FigureItem", "Section", "ReportContent", "assemble", "fmt",
           "SUMMARY_COLUMNS"]

NA = "n/a"
#: Resolution of a strike's figure in the HTML (dots per inch; 10.6 x 5.9 in: 954 x 531 px).
STRIKE_DPI = 90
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


@dataclass(frozen=True, eq=False)
class FigureItem:
    """A figure with its title and caption; ``key`` is unique in the report.

    The figure is drawn when first asked for (:attr:`figure`, by ``build``) and dropped by
    :meth:`release`, so a report of many strikes holds one drawn figure at a time. A figure
    that cannot be drawn becomes a page saying why (:attr:`error`). ``png`` holds ready-made PNG
    bytes when the figure comes from elsewhere as an image (the HTML embeds them as they are),
    or the PNG once rendered (:meth:`png_bytes`). ``dpi`` is the HTML image's resolution.
    """

    key: str
    title: str
    caption: str
    build: Callable[[], Figure]
    png: bytes | None = None
    dpi: int = 110
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def figure(self) -> Figure:
        if "figure" not in self._cache:
            try:
                self._cache["figure"] = self.build()
            except Exception as exc:  # a figure that cannot be drawn is reported, not fatal
                self._cache["error"] = (f"{self.title}: could not be drawn "
                                        f"({exc.__class__.__name__}: {exc})")
                fig = Figure(figsize=(8.0, 2.0))
                fig.text(0.5, 0.5, self._cache["error"], ha="center", va="center", fontsize=9,
                         wrap=True)
                self._cache["figure"] = fig
        return self._cache["figure"]

    @property
    def error(self) -> str | None:
        """Why the figure could not be drawn (once drawn), else ``None``."""
        return self._cache.get("error")

    def png_bytes(self, render: Callable[[Figure, int], bytes]) -> bytes:
        """The PNG of the figure, rendered once by ``render(figure, dpi)`` and kept."""
        if self.png is not None:
            return self.png
        if "png" not in self._cache:
            self._cache["png"] = render(self.figure, self.dpi)
        return self._cache["png"]

    def release(self) -> None:
        """Drop the drawn figure (a PNG rendered from it is kept)."""
        fig = self._cache.pop("figure", None)
        if fig is not None:
            fig.clear()


@dataclass(frozen=True)
class Section:
    """A report section: text lines, tables, figures and a list of what is missing for it.

    ``dense``: a strike's section, one page in the PDF (its text lines above its one figure).
    ``figures_first``: figures before tables (the session's overview before its table).
    """

    id: str
    title: str
    tables: tuple[Table, ...] = ()
    figures: tuple[FigureItem, ...] = ()
    missing: tuple[str, ...] = ()
    text: tuple[str, ...] = ()
    dense: bool = False
    figures_first: bool = False


@dataclass(frozen=True)
class ReportContent:
    """Everything a report shows, as display strings and figures (drawn when rendered)."""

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
            f.release()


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
          build: Callable[[], Figure], *, dpi: int = 110) -> None:
    """Add a figure drawn later by ``build`` (``missing`` is kept for the callers' symmetry:
    a figure that fails says so on its page and in :func:`all_missing`)."""
    items.append(FigureItem(key=key, title=title, caption=caption, build=build, dpi=dpi))


def _params_text(mf: Any) -> str:
    return ", ".join(
        f"{k}={fmt(v, '.3f')}" + (f"±{fmt(mf.stderr[k], '.2g')}" if k in mf.stderr
                                   and math.isfinite(mf.stderr[k]) else "")
        for k, v in mf.params.items())


def _fit_lines(tr: TrialResults) -> list[str]:
    if tr.fit is None:
        return []
    out = []
    for name in ("strike", "prepare_strike"):
        mf = tr.fit.fits().get(name)
        if mf is None:
            continue
        out.append(f"fit {name}{' (chosen)' if name == tr.fit.model else ''}: RMSE "
                   f"{fmt(mf.rmse_m, '.2f', scale=1e3)} mm, R² {fmt(mf.r2, '.4f')}, BIC "
                   f"{fmt(mf.bic, '.1f')}; {_params_text(mf)} (m, s, overlap %)")
    if out:
        out[-1] += f"; onset t0 = {fmt(tr.fit.t0, '.3f')} s"
    return out


def _load_line(meta: Mapping[str, Any]) -> str | None:
    """The load model of ROBOT.json's ``torque`` block in one line."""
    torque = meta.get("torque")
    if not isinstance(torque, Mapping):
        return None
    load = torque.get("load") if isinstance(torque.get("load"), Mapping) else {}
    parts = [f"tool {fmt(load.get('tool_mass_kg'), '.3g')} kg at "
             f"{fmt(load.get('tool_offset_m'), '.3g')} m"]
    whip = load.get("whip")
    if isinstance(whip, Mapping):
        parts.append(f"whip {fmt(whip.get('mass_kg'), '.3g')} kg ({whip.get('source', '?')}), "
                     f"its force: {load.get('whip_force', 'n/a')}")
    else:
        parts.append("no whip")
    parts.append(f"payload {fmt(load.get('payload_kg'), '.3g')} of "
                 f"{fmt(load.get('payload_max_kg'), '.3g')} kg")
    peak = torque.get("peak_abs_tau_nm")
    if isinstance(peak, Sequence) and len(peak) == 7:
        parts.append("peak |τ| " + " ".join(fmt(v, ".3g") for v in peak) + " N·m")
    return "load model: " + "; ".join(parts)


def _robot_lines(tr: TrialResults) -> list[str]:
    if tr.robot is None:
        return []
    util = dict(tr.robot.utilisation())
    src = "ROBOT.json"
    if not util:
        util = robot_utilisation(tr.robot)
        src = f"computed from ROBOT.csv ({FR3_LIMITS_SOURCE})"
    torque = tr.robot.meta.get("torque")
    if isinstance(torque, Mapping) and isinstance(torque.get("utilisation"), Mapping):
        for limit, vals in torque["utilisation"].items():
            util.setdefault(str(limit), np.asarray(vals, float))
    per_joint = "; ".join(f"{limit} [" + " ".join(fmt(v, ".0f", scale=100)
                                                  for v in np.asarray(vals, float)) + "]"
                          for limit, vals in util.items() if np.asarray(vals).size == 7)
    other = "; ".join(f"{limit} {fmt(np.max(np.asarray(vals, float)), '.0f', scale=100)} %"
                      for limit, vals in util.items() if np.asarray(vals).size != 7)
    lines = [f"robot limit use, max |value| / limit per joint J1..J7 (%, {src}): {per_joint}"
             + (f"; other limits: {other}" if other else "")]
    meta = tr.robot.meta
    facts = []
    for key, label in (("anchor", "anchor (m)"), ("scale", "scale"), ("tool_offset_m", "tool offset (m)"),
                       ("strategy_start_s", "strategy starts (s)"), ("time_scale", "time scale")):
        if key in meta:
            v = meta[key]
            facts.append(f"{label} " + (", ".join(fmt(x, '.3f') for x in v)
                                        if isinstance(v, (list, tuple)) else fmt(v, ".3f")))
    load = _load_line(meta)
    lines.append("; ".join(facts) + (("; " if facts else "") + load if load else ""))
    return [ln for ln in lines if ln]


def executed_line(tr: TrialResults) -> str | None:
    """What the executed record says: cycles, completion, tracking and the executed whip."""
    rec = tr.executed
    if rec is None:
        return None
    meta = rec.meta
    parts = [f"executed on the robot (robot/{tr.name}.executed.parquet): {rec.n_cycles} cycles, "
             + ("completed" if rec.completed else f"stopped ({rec.error or 'not completed'})")
             + f", {meta.get('skipped_cycles', 'n/a')} skipped"]
    if tr.robot is not None and tr.robot.has_trajectory:
        te = tracking_error(rec, tr.robot.q)
        if te.n_cycles:
            j = int(np.argmax(te.max_abs_rad))
            parts.append(f"tracking |q - q_file| max {1e3 * te.max_abs_rad[j]:.2f} mrad (J{j + 1}),"
                         f" RMS up to {1e3 * float(np.max(te.rms_rad)):.2f} mrad over "
                         f"{te.n_cycles} cycles")
    whip = meta.get("whip")
    if isinstance(whip, Mapping):
        d = whip.get("min_tip_distance_m")
        hit = whip.get("target_hit")
        pred = whip.get("predicted_min_tip_distance_m")
        parts.append(f"executed whip closest approach {fmt(d, '.2f', scale=100)} cm: "
                     + _yes_no(hit if isinstance(hit, bool) else None, "hit", "miss")
                     + f" (ROBOT.json predicted {fmt(pred, '.2f', scale=100)} cm)")
        notes = [str(n) for n in whip.get("notes") or []]
        if notes:
            parts.append("; ".join(notes))
    return "; ".join(parts)


def _summary_line(s: TrialSummary) -> str:
    row = dict(zip(SUMMARY_COLUMNS, _summary_row(s), strict=True))
    return " · ".join(f"{k} {v}" for k, v in row.items() if k != "trial")


def _trial_section(tr: TrialResults, summary: TrialSummary) -> Section:
    figs: list[FigureItem] = []
    missing = list(tr.problems)
    slug = _slug(tr.name)
    text = [_summary_line(summary), *_fit_lines(tr), *_robot_lines(tr)]
    if (ex := executed_line(tr)) is not None:
        text.append(ex)
    if tr.trial is not None and not P.has_marker(tr.trial, "handle"):
        missing.append("no handle marker in the trial: handle path not drawn")
    if tr.trial is not None and tr.sim is not None:
        series = tip_error_series(tr)
        if series is None:
            missing.append("no tip marker in the trial: simulated tip not compared")
        elif series[1].size == 0:
            missing.append(
                f"the simulation ({tr.sim.t[0]:.3f}-{tr.sim.t[-1]:.3f} s) has no recorded tip "
                f"sample in its span (trial {tr.trial.time[0]:.3f}-{tr.trial.time[-1]:.3f} s):"
                " tip error not computed")
    if tr.robot is not None and not tr.robot.has_trajectory:
        missing.append("robot export refused: no joint trajectory (ROBOT.csv) to draw")
    if tr.robot is not None and tr.robot.has_trajectory and not tr.robot.has_torques:
        missing.append("ROBOT.csv has no joint torques (written before tau1..tau7): torque use "
                       "not drawn")
    if any(p is not None for p in (tr.trial, tr.fit, tr.sim, tr.robot)):
        caption = ("Top: handle path in the motion plane with both minimum-jerk fits; handle speed "
                   "(dotted: fitted onset); recorded and simulated tip with the target; tip error "
                   "over time against the 5 cm line. Middle: marker coverage (recorded, filled by "
                   "the smoother, missing). Middle and bottom: the FR3 trajectory as the use of "
                   "each limit per joint over time (|value| / limit; dashed: the limit, dotted: "
                   f"the strategy starts; limits of {FR3_LIMITS_SOURCE})"
                   + ("; commanded against executed joint paths and the tracking error."
                      if tr.executed is not None else "."))
        _draw(figs, missing, f"{slug}-strike", "Strike at a glance", caption,
              lambda: P.strike_figure(tr), dpi=STRIKE_DPI)
    return Section(id=f"trial-{slug}", title=f"Trial {tr.name}", text=tuple(text),
                   figures=tuple(figs), missing=tuple(missing), dense=True)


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
            key="hitmap", title="Hit map (A) and effort maps (B, C)", build=lambda: fig, png=png,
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
    if "J_effort_dynamic" in df.columns:
        _draw(figs, missing, "effort-dynamic", "Effort beyond holding the whip still",
              "J_effort_dynamic = sum of |lambda - lambda_0|^2 over the 1 kHz samples (N²; "
              "lambda_0 the handle force holding the whip at rest; not part of J) of both "
              "strategies on the targets both hit, on one colour scale, and their ratio "
              "(preparing and striking / striking only; blue: preparing needs less).",
              lambda: P.dynamic_effort_figure(df))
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
        wide = F.per_target(df)
        both = wide["hit_strike"] & wide["hit_prepare_strike"]
        a, b = f"{eff_key}_prepare_strike", f"{eff_key}_strike"
        if both.any() and a in wide and b in wide:
            less = int((wide.loc[both, a] < wide.loc[both, b]).sum())
            ratio = float(np.median(wide.loc[both, a].to_numpy(float)
                                    / wide.loc[both, b].to_numpy(float)))
            text.append(f"Targets hit by both strategies: {int(both.sum())}; preparing and "
                        f"striking needs less effort ({eff_key}) on {less} of them; median "
                        f"effort ratio (preparing and striking / striking only) {ratio:.5g}.")
            if "J_effort_dynamic" in df.columns:
                text.append(_dynamic_text(df))
        else:
            text.append("No target is hit by both strategies: effort cannot be compared.")
    return Section(id="hitmap", title="Hit map and effort maps", text=tuple(text),
                   tables=(Table(("strategy", "targets", "hits", "farthest hit x (m)",
                                  "highest hit z (m)",
                                  f"median {eff_key or 'effort'} of hits ({eff_unit})"),
                                 tuple(rows), title="Hit map counts"),),
                   figures=tuple(figs), missing=tuple(missing))


def _dynamic_text(df: Any) -> str:
    d = df.copy()
    d["strategy"] = d["strategy"].astype(str).str.replace("-", "_")
    wide = F.per_target(d)
    dyn = d.pivot_table(index=["target_x", "target_z"], columns="strategy",
                        values="J_effort_dynamic", aggfunc="first").reset_index()
    wide = wide.merge(dyn, on=["target_x", "target_z"], how="left")
    both = wide["hit_strike"] & wide["hit_prepare_strike"]
    if "strike" not in wide or "prepare_strike" not in wide:
        return "J_effort_dynamic: not given for both strategies."
    r = (wide.loc[both, "prepare_strike"] / wide.loc[both, "strike"]).to_numpy(float)
    r = r[np.isfinite(r)]
    if not r.size:
        return "J_effort_dynamic: no common hit with a finite value for both strategies."
    return (f"Effort beyond holding the whip still (J_effort_dynamic): preparing and striking "
            f"needs less on {int(np.sum(r < 1.0))} of {r.size} common hits; ratio median "
            f"{np.median(r):.4g}, range {r.min():.4g}-{r.max():.4g}.")


def _segmentation_section(res: SessionResults) -> Section | None:
    captures = session_captures(res.session)
    if not captures:
        return None
    trials = {t.name: t.trial for t in res.trials if t.trial is not None}
    figs: list[FigureItem] = []
    chunk = 4
    for k in range(0, len(captures), chunk):
        part = captures[k:k + chunk]
        _draw(figs, [], f"segmentation-{k // chunk + 1}",
              "Captures split into strikes" + (f" ({k + 1}-{k + len(part)})"
                                               if len(captures) > chunk else ""),
              "Handle speed over the capture's time (the splitter's smoothed speed of each "
              "strike's own trial), the strike windows shaded and named after their trials. "
              "The results folder keeps only the strikes' trials: between two windows (rest "
              "beyond the margins) the capture is not drawn.",
              lambda part=part: P.segmentation_figure(part, trials))
    rows = tuple((name, str(len(names)), ", ".join(f"{n} {a:.2f}-{b:.2f} s"
                                                   for n, (a, b) in zip(names, wins, strict=True)))
                 for name, wins, names in captures)
    return Section(id="segmentation", title="Segmentation into strikes",
                   text=(f"split: {res.session.get('split', 'n/a')}; {len(captures)} capture(s) "
                         "of several strikes.",),
                   tables=(Table(("capture", "strikes", "windows (capture time)"), rows),),
                   figures=tuple(figs))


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
    overview: list[FigureItem] = []
    if summaries:
        _draw(overview, [], "overview", "Strikes compared",
              "Across the strikes (colour: the chosen strategy): strategy counts with the hits "
              "among them, the chosen fit's RMSE, the model's mean tip error against the 5 cm "
              "check, the recorded tip's closest approach against the 1 cm hit radius, robot "
              "export statuses, and the largest use of any robot limit.",
              lambda: P.overview_figure(summaries))
    sections.append(Section(id="summary", title="Session summary", tables=(summary,),
                            figures=tuple(overview), figures_first=True))
    if res.whip is not None:
        sections.append(Section(id="whip", title="Identified whip", tables=_whip_tables(res.whip)))
    else:
        sections.append(Section(id="whip", title="Identified whip",
                                missing=("no whip.json: whip parameters unknown",)))
    sections.append(_hitmap_section(res))
    if (seg := _segmentation_section(res)) is not None:
        sections.append(seg)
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
        out.extend(f"{s.title}: {f.error}" for f in s.figures if f.error is not None)
    return out


def table_cells(tables: Sequence[Table]) -> list[str]:
    """All cells of some tables (for tests and text checks)."""
    return [c for t in tables for r in t.rows for c in r]

