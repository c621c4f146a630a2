"""Every figure has labelled axes with units."""

from __future__ import annotations

import re

from mocapwhip.reports import figures as F
from mocapwhip.reports.results import load_results

UNIT = re.compile(r"\([^)]+\)")


def _check_axes(fig):
    axes = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert axes
    for ax in axes:
        if not ax.get_visible():
            continue
        xl, yl = ax.get_xlabel(), ax.get_ylabel()
        shared_x = ax.get_shared_x_axes().get_siblings(ax)
        # shared x axes are labelled on the bottom row only
        if not xl:
            assert any(UNIT.search(o.get_xlabel()) for o in shared_x), ax
        else:
            assert UNIT.search(xl), xl
        shared_y = ax.get_shared_y_axes().get_siblings(ax)
        if not yl:
            assert any(UNIT.search(o.get_ylabel()) for o in shared_y), ax
        else:
            assert UNIT.search(yl), yl
    for ax in fig.axes:
        if ax.get_label() == "<colorbar>":
            assert UNIT.search(ax.get_ylabel() or ax.get_xlabel())


def test_all_figures_have_unit_labels(results_dir):
    root, _ = results_dir
    res = load_results(root)
    tr = {t.name: t for t in res.trials}["strike01"]
    figs = [F.coverage_figure(tr.trial), F.handle_figure(tr.trial, tr.fit), F.tip_figure(tr),
            F.robot_figure(tr.robot), F.hitmap_figure(res.hitmap),
            F.effort_figure(res.hitmap), F.handle_figure(None, tr.fit)]
    for fig in figs:
        _check_axes(fig)


def test_dense_figures_have_unit_labels(results_dir):
    from mocapwhip.reports import panels as P
    from mocapwhip.reports.results import session_captures
    from mocapwhip.reports.summary import summarize_trial

    res = load_results(results_dir[0])
    by = {t.name: t for t in res.trials}
    figs = [P.overview_figure([summarize_trial(t) for t in res.trials]),
            P.strike_figure(by["strike01"]), P.strike_figure(by["prep01"]),
            P.segmentation_figure(session_captures(res.session),
                                  {n: t.trial for n, t in by.items()}),
            P.dynamic_effort_figure(res.hitmap)]
    for fig in figs:
        _check_axes(fig)


def test_hitmap_categories_counted(results_dir):
    root, _ = results_dir
    res = load_results(root)
    fig = F.hitmap_figure(res.hitmap)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    # 5 x 4 grid: striking hits x <= 0.5 (3 columns), preparing x <= 0.6 (4 columns)
    assert labels == ["neither (4)", "striking only (0)", "preparing and striking only (4)",
                      "both strategies (12)"]
