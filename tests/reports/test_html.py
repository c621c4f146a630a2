"""The HTML report: one self-contained file that embeds every figure and shows the numbers."""

from __future__ import annotations

import base64

import numpy as np
from html.parser import HTMLParser

class _Collect(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.imgs: list[str] = []
        self.links: list[str] = []
        self.scripts = 0
        self.external: list[str] = []
        self.text: list[str] = []
        self.ids: set[str] = set()
        self.stack: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.ids.add(a["id"])
        if tag == "img":
            self.imgs.append(a.get("src", ""))
        if tag == "script":
            self.scripts += 1
        for key in ("href", "src"):
            v = a.get(key)
            if v is not None and tag != "img":
                self.links.append(v)
            if v is not None and not (v.startswith("#") or v.startswith("data:")):
                self.external.append(v)
        if tag == "link":
            self.external.append(str(a))

    def handle_data(self, data):
        if data.strip():
            self.text.append(data.strip())


def test_html_is_self_contained_and_embeds_every_figure(built_report):
    root, _, out = built_report
    html = out.html.read_text(encoding="utf-8")
    p = _Collect()
    p.feed(html)
    p.close()
    assert p.external == [] and p.scripts == 0
    assert len(p.imgs) == out.n_figures == len(out.figure_keys)
    # one figure per strike, after the session's: the strikes compared, the planning module's
    # hit map, the effort beyond holding the whip still and the split capture
    assert out.figure_keys == ("overview", "hitmap", "effort-dynamic", "segmentation-1",
                               "prep01-strike", "strike01-strike")
    for src in p.imgs:
        assert src.startswith("data:image/png;base64,")
        png = base64.b64decode(src.split(",", 1)[1], validate=True)
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    # every in-page link points to an element of the page
    assert p.links and all(href[1:] in p.ids for href in p.links)
    assert "url(" not in html and "@import" not in html


def test_html_contains_the_summary_numbers(built_report):
    root, _, out = built_report
    p = _Collect()
    p.feed(out.html.read_text(encoding="utf-8"))
    cells = set(p.text)
    from mocapwhip.reports.content import _summary_row

    for s in out.summaries:
        for cell in _summary_row(s):
            assert cell in cells, cell
    # the strike01 row in closed-form terms: RMSE 1.23 mm, R² 0.9987, peak handle 1.875 D / t_f
    assert {"1.23", "0.9987", "0.59", "hit", "pass", "exported"} <= cells


def test_hitmap_figures_of_the_planning_module_and_the_reports_own(results_dir, monkeypatch):
    from mocapwhip.reports import content as C
    from mocapwhip.reports.results import load_results

    res = load_results(results_dir[0])
    planning = C._planning_hitmap(res.hitmap)
    assert planning is not None  # the planning module's PNG is embedded as it is
    fig, png = planning
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(fig.axes) == 1
    # when plot_hitmap cannot draw a table, the report draws its own two figures
    monkeypatch.setattr(C, "_planning_hitmap", lambda df: None)
    sec = C._hitmap_section(res)
    assert [f.key for f in sec.figures] == ["hitmap", "effort", "effort-dynamic"]
    rows = {r[0]: r for r in sec.tables[0].rows}
    assert rows["strike"][1:5] == ("20", "12", "0.500", "-0.600")
    assert rows["prepare_strike"][1:5] == ("20", "16", "0.600", "-0.600")
    assert "12 of them" in sec.text[0]
    # synthetic efforts: (15 + 10 x - 5 z) / (20 + 10 x - 5 z) as lambda_rms = sqrt(J / 2000)
    x, z = np.meshgrid([0.3, 0.4, 0.5], [-0.9, -0.8, -0.7, -0.6])
    ratio = np.median(np.sqrt((15 + 10 * x - 5 * z) / (20 + 10 * x - 5 * z)))
    assert f"ratio (preparing and striking / striking only) {ratio:.5g}" in sec.text[0]
    # the effort beyond holding the whip still: (4 + x) / (5 + x) on the 12 common hits
    assert (f"needs less on 12 of 12 common hits; ratio median {4.4 / 5.4:.4g}, range "
            f"{4.3 / 5.3:.4g}-{4.5 / 5.5:.4g}") in sec.text[1]
