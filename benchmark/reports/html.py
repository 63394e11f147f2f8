"""The HTML report of a sweep: ``DIR/report/index.html`` with its pictures in ``report/img/``.

Made from store rows alone (no episode is re-run): the two-axis figure of control against task
reliability with its Pareto front, the leaderboard table (ordered by Pareto layer; references
that take no input shown, not ranked; metrics equal for every controller left out, and named),
the paper-style consistency heatmaps (every painting of a condition layered after its best
alignment onto the template), a plot of every metric that tells controllers apart with its
confidence intervals on an axis zoomed to the data, a gallery of paintings and the provenance
of the numbers. The page is a single file with inline CSS and relative
links to local PNGs, so it works offline, copied elsewhere, or committed next to the results.
This module decides what the page shows and has its pictures drawn
(:mod:`acord_bench.reports.html_pictures`); :mod:`acord_bench.reports.html_page` makes that
the page's text and numbers and renders it through the Jinja2 template
``templates/report.html.j2`` (its CSS ``templates/report.css``) with autoescaping.
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path

from acord_bench.outputs import write_text_atomic
from acord_bench.reports.html_page import GalleryItem, render_page
from acord_bench.reports.html_pictures import (
    HEAT_PX,
    THUMB_PX,
    BoolRaster,
    _box,
    _fit,
    _heat_image,
    _heat_lut,
    _metric_plot,
    _recorded_alignment,
    _save,
    _scale_image,
    _slug,
    _Template,
    _Templates,
    _union,
    aligned_density,
    pareto_plot,
)
from acord_bench.reports.leaderboard import ranking, summarise
from acord_bench.reports.ranking import OVERALL, SummaryTable
from acord_bench.stats import PairedComparison
from acord_bench.store import EpisodeRow, StoredTemplate

__all__ = ["aligned_density", "write_report"]

#: A condition's heatmap layers at most this many paintings (the lowest seeds), so a report
#: of a research-scale store stays quick; the page says when it sampled.
HEAT_MAX_PAINTINGS = 200


class PictureNames:
    """One report's picture paths, each its own: ``img/<kind>_<slug>.png``, and where another
    set of names took that path already (``_`` joins them, and names may hold ``_``: user
    ``a_b`` on scenario ``s`` and user ``b`` on scenario ``s_a``), ``-2``, ``-3``, ... after it,
    in the order the report asks (its rows' sorted order: the same names every time)."""

    def __init__(self) -> None:
        self._taken: dict[str, tuple[str, ...]] = {}

    def path(self, kind: str, *parts: str) -> str:
        base = f"img/{kind}_{_slug(*parts)}"
        rel, n = f"{base}.png", 2
        while self._taken.setdefault(rel, (kind, *parts)) != (kind, *parts):
            rel, n = f"{base}-{n}.png", n + 1
        return rel


def write_report(
    rows: Sequence[EpisodeRow],
    out_dir: Path,
    *,
    title: str,
    provenance: list[str],
    templates: Mapping[str, StoredTemplate],
    folder: str = "report",
    paired: Sequence[PairedComparison] = (),
    links: Sequence[tuple[str, str]] = (),
    table: SummaryTable | None = None,
) -> Path:
    """Write ``out_dir/FOLDER/index.html`` and its PNGs in ``out_dir/FOLDER/img/``.

    The rows are of one protocol; ``paired`` are their paired comparisons
    (:func:`acord_bench.reports.leaderboard.paired`) and ``links`` (label, relative URL)
    lead to the other protocols' pages; ``table`` is their :func:`summarise` table, when
    already made.

    ``templates`` are the store's (:meth:`ResultsStore.templates`): the report draws and
    aligns against them and never builds a world. Rows with status ``'error'`` (and rows
    without a painting) are listed with their reason and left out of every picture; the
    table counts them as the leaderboard does. Returns the path of ``index.html``.
    """
    from PIL import Image

    from acord_bench.scenarios.render import painting_image

    report = Path(out_dir) / folder
    img_dir = report / "img"
    img_dir.mkdir(parents=True, exist_ok=True)

    rows = list(rows)
    table = summarise(rows) if table is None else table
    scenarios = sorted({s for (_, s) in table if s != OVERALL})
    order = ranking(table, rows)
    controllers = order.order
    users = sorted({r.user for r in rows})
    tpl_of = _Templates(templates, rows)
    notes: list[str] = []

    # Rows with a painting per condition; a painting is decoded only where a picture uses it
    # (a heatmap's sample, a gallery thumbnail), so a store of 100,000 episodes stays cheap.
    paints: dict[tuple[str, str], list[EpisodeRow]] = defaultdict(list)
    for row in rows:
        if row.status != "ok":
            continue
        if row.paint_blob is None:
            notes.append(
                f"{row.controller} / {row.scenario} / {row.user} / seed {row.seed}: "
                "no painting stored, left out of the pictures"
            )
            continue
        paints[(row.controller, row.scenario)].append(row)
    for members in paints.values():
        members.sort(key=lambda r: (r.seed, r.user))

    def decoded(row: EpisodeRow, tpl: _Template) -> BoolRaster | None:
        paint = row.paint()
        if paint is not None and paint.shape != tpl.raster.shape:
            notes.append(
                f"{row.controller} / {row.scenario} / {row.user} / seed {row.seed}: "
                f"painting {paint.shape} does not match the template "
                f"{tpl.raster.shape}, left out of the pictures"
            )
            return None
        return paint

    for s in scenarios:
        tpl = tpl_of.get(s)
        if isinstance(tpl, str):
            notes.append(f"scenario {s}: no template ({tpl}); its pictures are left out")

    lut = _heat_lut()
    scale_rel = "img/heat_scale.png"
    scale_size = _save(Image.fromarray(_scale_image(lut)), report / scale_rel)

    # (2) heatmaps: every painting of a condition, or the first HEAT_MAX_PAINTINGS by seed
    heat: dict[tuple[str, str], tuple[str, tuple[int, int], int]] = {}
    names = PictureNames()  # each picture its own file, whatever its names hold
    for (c, s), members in sorted(paints.items()):
        tpl = tpl_of.get(s)
        if isinstance(tpl, str):
            continue
        sample = [
            (r, q) for r in members[:HEAT_MAX_PAINTINGS] if (q := decoded(r, tpl)) is not None
        ]
        if not sample:
            continue
        density, _ = aligned_density(
            (q for _, q in sample),
            tpl.raster,
            resolution=tpl.resolution,
            window=tpl.box,
            recorded=[_recorded_alignment(r, tpl) for r, _ in sample],
        )
        rel = names.path("heat", c, s)
        size = _save(
            _fit(_heat_image(density, tpl.raster, lut), tpl.box, HEAT_PX), report / rel, colors=128
        )
        heat[(c, s)] = (rel, size, len(sample))
        if len(members) > HEAT_MAX_PAINTINGS:
            notes.append(
                f"heatmap {c} / {s}: the first {len(sample)} of {len(members)} paintings by seed"
            )

    # (1) control against task reliability; (3) every metric that tells controllers apart
    pareto_rel = "img/pareto.png"
    protocols = sorted({r.protocol for r in rows})
    pareto = (
        pareto_rel,
        pareto_plot(table, order, report / pareto_rel, title=f"protocol {', '.join(protocols)}"),
    )
    plots = []
    for m in order.metrics:
        rel = f"img/bars_{m.name}.png"
        size = _metric_plot(
            m.name, m.title, m.better, table, controllers, scenarios, report / rel, order.references
        )
        plots.append((rel, size, m.title))

    # (4) gallery: the lowest seed of each controller x scenario x user
    gallery: dict[tuple[str, str, str], GalleryItem] = {}
    for (c, s), members in sorted(paints.items()):
        tpl = tpl_of.get(s)
        if isinstance(tpl, str):
            continue
        first: dict[str, EpisodeRow] = {}
        for row in members:
            if row.user not in first or row.seed < first[row.user].seed:
                first[row.user] = row
        for u, row in sorted(first.items()):
            paint = decoded(row, tpl)
            if paint is None:
                continue
            box = tpl.box
            zoomed = False
            if paint.any():
                wider = tuple(_union(box, _box(paint, 4)))
                zoomed = wider != box
                box = wider
            rel = names.path("paint", c, s, u)
            size = _save(_fit(painting_image(paint, tpl.raster), box, THUMB_PX), report / rel)
            label = (
                f"seed {row.seed} · coverage {_score(row, 'coverage')} · "
                f"consistency {_score(row, 'consistency')}"
            )
            failure = row.failure or (None if row.scores.get("success", True) else "failed")
            gallery[(c, s, u)] = GalleryItem(rel, size, label, failure, zoomed)
    errors = [r for r in rows if r.status != "ok"]
    for r in errors:
        key = (r.controller, r.scenario, r.user)
        if key not in gallery:
            gallery[key] = GalleryItem(None, (0, 0), "no painting", f"error: {r.failure}")

    page = render_page(
        title,
        provenance,
        rows,
        table,
        order,
        scenarios,
        users,
        heat,
        (scale_rel, scale_size),
        plots,
        gallery,
        errors,
        notes,
        paired,
        links,
        pareto,
    )
    index = write_text_atomic(report / "index.html", page)
    # Pictures of conditions no longer in the rows go only now, after the new page: a run
    # killed while drawing leaves the last page with every picture it shows.
    shown = set(re.findall(r"img/[^\"'<>]+?\.png", page))
    for old in img_dir.glob("*.png"):
        if f"img/{old.name}" not in shown:
            old.unlink()
    return index


def _score(row: EpisodeRow, key: str) -> str:
    value = row.scores.get(key)
    return "n/a" if value is None or math.isnan(float(value)) else f"{float(value):.2f}"
