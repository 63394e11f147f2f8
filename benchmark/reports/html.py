"""The HTML report of a sweep: ``DIR/report/index.html`` with its pictures in ``report/img/``.

Made from store rows alone (no episode is re-run): the two-axis figure of control against task
reliability with its Pareto front, the leaderboard table (ordered by Pareto layer; references
that take no input shown, not ranked; metrics equal for every controller left out, and named),
the paper-style consistency heatmaps (every painting of a condition layered after its best
alignment onto the template), a plot of every metric that tells controllers apart with its
confidence intervals on an axis zoomed to the data, a gallery of paintings and the provenance
of the numbers. The page is a single file with inline CSS and relative
links to local PNGs, so it works offline, copied elsewhere, or committed next to the results.
This module gathers the page's content as plain text and numbers; the page itself is the
Jinja2 template ``templates/report.html.j2`` (its CSS ``templates/report.css``), rendered with
autoescaping, so every name is escaped by Jinja2; :mod:`acord_bench.reports.html_pictures`
draws the pictures.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

from acord_bench.metrics import BY_NAME, Metric
from acord_bench.reports.html_pictures import (
    HEAT_PX,
    THUMB_PX,
    BoolRaster,
    Table,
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
from acord_bench.reports.leaderboard import ORDER_TEXT, SummaryTable, equal_line, ranking, summarise
from acord_bench.reports.ranking import Cell, Ranking
from acord_bench.stats import PairedComparison
from acord_bench.store import EpisodeRow, StoredTemplate

if TYPE_CHECKING:
    import jinja2
    import markupsafe

__all__ = ["aligned_density", "write_report"]

#: A condition's heatmap layers at most this many paintings (the lowest seeds), so a report
#: of a research-scale store stays quick; the page says when it sampled.
HEAT_MAX_PAINTINGS = 200

# -- HTML -------------------------------------------------------------------------------------
# The page is the Jinja2 template templates/report.html.j2 (with its CSS, report.css), rendered
# with autoescaping: what this module hands it is plain text and numbers, escaped there.


@cache
def _environment() -> jinja2.Environment:
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.PackageLoader("acord_bench.reports", "templates"),
        autoescape=True,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        undefined=jinja2.StrictUndefined,
    )
    env.filters["code_spans"] = _code_spans
    return env


def _code_spans(text: str) -> markupsafe.Markup:
    """Escaped text with markdown's `code` spans kept (provenance lines come as markdown)."""
    import markupsafe

    parts = str(text).split("`")
    return markupsafe.Markup("").join(
        markupsafe.Markup("<code>{}</code>").format(p) if i % 2 else markupsafe.escape(p)
        for i, p in enumerate(parts)
    )


def _cell_title(cell: Cell) -> str:
    if math.isnan(cell.low):
        return f"{cell.n_seeds} seed(s), no interval"
    return f"95% CI [{cell.low:.4g}, {cell.high:.4g}] over {cell.n_seeds} seeds"


@dataclass(frozen=True)
class _BoardCell:
    text: str
    title: str
    best: bool


@dataclass(frozen=True)
class _BoardRow:
    controller: str
    reference: bool
    episodes: str
    layer: str
    cells: list[_BoardCell]


@dataclass(frozen=True)
class _Board:
    metrics: Sequence[Metric]
    rows: list[_BoardRow]


def _board(table: Table, scenario: str, rows: Sequence[EpisodeRow]) -> _Board:
    order = ranking(table, rows, scenario)
    metrics = order.metrics
    best: dict[str, float] = {}
    for key, higher in ((m.name, m.higher_is_better) for m in metrics):
        # the best of the ranked controllers (a reference is not in the running)
        means = [table[(c, scenario)][key].mean for c in order.ranked]  # type: ignore[union-attr]
        means = [m for m in means if not math.isnan(m)]
        if means:
            best[key] = max(means) if higher else min(means)
    out = []
    for c in order.order:
        entry = table[(c, scenario)]
        ref = c in order.references
        notes = []
        if entry["errors"]:
            notes.append(f"{entry['errors']} errors")
        if entry["task_failures"]:
            notes.append(f"{entry['task_failures']} failed")
        episodes = f"{entry['episodes']}" + (f" ({', '.join(notes)})" if notes else "")
        cells = []
        for key in (m.name for m in metrics):
            cell = entry[key]
            assert isinstance(cell, Cell)
            hit = (
                not ref
                and key in best
                and not math.isnan(cell.mean)
                and math.isclose(cell.mean, best[key], rel_tol=1e-9, abs_tol=1e-12)
            )
            cells.append(_BoardCell(cell.fmt(3), _cell_title(cell), hit))
        out.append(_BoardRow(c, ref, episodes, order.layer_text(c), cells))
    return _Board(metrics, out)


@dataclass
class _Gallery:
    rel: str | None
    size: tuple[int, int]
    label: str
    failure: str | None
    zoomed: bool = False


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
    for old in img_dir.glob("*.png"):  # pictures of conditions no longer in the rows
        old.unlink()

    rows = list(rows)
    table = summarise(rows) if table is None else table
    scenarios = sorted({s for (_, s) in table if s != "all"})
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
    for (c, s), members in paints.items():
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
        rel = f"img/heat_{_slug(c, s)}.png"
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
            m.name,
            m.title,
            m.higher_is_better,
            table,
            controllers,
            scenarios,
            report / rel,
            order.references,
        )
        plots.append((rel, size, m.title))

    # (4) gallery: the lowest seed of each controller x scenario x user
    gallery: dict[tuple[str, str, str], _Gallery] = {}
    for (c, s), members in paints.items():
        tpl = tpl_of.get(s)
        if isinstance(tpl, str):
            continue
        first: dict[str, EpisodeRow] = {}
        for row in members:
            if row.user not in first or row.seed < first[row.user].seed:
                first[row.user] = row
        for u, row in first.items():
            paint = decoded(row, tpl)
            if paint is None:
                continue
            box = tpl.box
            zoomed = False
            if paint.any():
                wider = tuple(_union(box, _box(paint, 4)))
                zoomed = wider != box
                box = wider
            rel = f"img/paint_{_slug(c, s, u)}.png"
            size = _save(_fit(painting_image(paint, tpl.raster), box, THUMB_PX), report / rel)
            label = (
                f"seed {row.seed} · coverage {_score(row, 'coverage')} · "
                f"consistency {_score(row, 'consistency')}"
            )
            failure = row.failure or (None if row.scores.get("success", True) else "failed")
            gallery[(c, s, u)] = _Gallery(rel, size, label, failure, zoomed)
    errors = [r for r in rows if r.status != "ok"]
    for r in errors:
        key = (r.controller, r.scenario, r.user)
        if key not in gallery:
            gallery[key] = _Gallery(None, (0, 0), "no painting", f"error: {r.failure}")

    page = _page(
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
    index = report / "index.html"
    tmp = index.with_suffix(".html.tmp")
    tmp.write_text(page, encoding="utf-8")
    tmp.replace(index)
    return index


def _score(row: EpisodeRow, key: str) -> str:
    value = row.scores.get(key)
    return "n/a" if value is None or math.isnan(float(value)) else f"{float(value):.2f}"


def _paired_rows(paired: Sequence[PairedComparison]) -> list[dict[str, object]]:
    out: list[dict[str, object]] = []
    for c in paired:
        ci = "n/a" if math.isnan(c.ci_low) else f"[{c.ci_low:.3f}, {c.ci_high:.3f}]"
        bf = "n/a" if math.isnan(c.bf10) else (f"{c.bf10:.3g}" if c.bf10 < 1e4 else "> 10000")
        metric = BY_NAME[c.metric].title if c.metric in BY_NAME else c.metric
        dz = "n/a" if math.isnan(c.dz) else f"{c.dz:+.2f} [{c.dz_low:+.2f}, {c.dz_high:+.2f}]"
        out.append(
            {
                "a": c.a,
                "b": c.b,
                "metric": metric,
                "n": c.n,
                "mean": f"{c.mean_difference:.3f}",
                "ci": ci,
                "bf": bf,
                "dz": dz,
                "evidence": c.evidence,
            }
        )
    return out


def _page(
    title: str,
    provenance: list[str],
    rows: list[EpisodeRow],
    table: Table,
    order: Ranking,
    scenarios: list[str],
    users: list[str],
    heat: dict[tuple[str, str], tuple[str, tuple[int, int], int]],
    scale: tuple[str, tuple[int, int]],
    plots: list[tuple[str, tuple[int, int], str]],
    gallery: dict[tuple[str, str, str], _Gallery],
    errors: list[EpisodeRow],
    notes: list[str],
    paired: Sequence[PairedComparison] = (),
    links: Sequence[tuple[str, str]] = (),
    pareto: tuple[str, tuple[int, int]] | None = None,
) -> str:
    controllers = order.order
    seeds = sorted({r.seed for r in rows})
    seed_text = (
        f"seeds {seeds[0]}–{seeds[-1]}"
        if seeds and seeds == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 1
        else "seeds " + ", ".join(map(str, seeds))
        if seeds
        else "no seeds"
    )

    heat_rows = []
    for c in controllers:
        cells: list[dict[str, object]] = []
        for s in scenarios:
            entry = table.get((c, s))
            if (c, s) not in heat:
                why = (
                    f"{entry['errors']} of {entry['episodes']} episodes could not run"
                    if entry and entry["errors"]
                    else "no template or no stored painting"
                )
                cells.append({"rel": None, "why": why})
                continue
            rel, size, n = heat[(c, s)]
            cons = entry["consistency"] if entry else None
            cells.append(
                {
                    "rel": rel,
                    "size": size,
                    "alt": f"{c} on {s}: aligned paintings",
                    "scenario": s,
                    "n": n,
                    "consistency": cons.fmt() if isinstance(cons, Cell) else None,
                }
            )
        overall = table[(c, "all")]["consistency"]
        assert isinstance(overall, Cell)
        tag = "reference" if c in order.references else f"layer {order.layer_text(c)}"
        heat_rows.append(
            {"controller": c, "tag": tag, "consistency": overall.fmt(), "cells": cells}
        )

    pictures = []
    for s in scenarios:
        grid = []
        for c in controllers:
            row_cells: list[dict[str, object] | None] = []
            for u in users:
                g = gallery.get((c, s, u))
                row_cells.append(
                    None
                    if g is None
                    else {
                        "rel": g.rel,
                        "size": g.size,
                        "alt": f"{c} on {s}, user {u}",
                        "user": u,
                        "label": g.label,
                        "failure": _first_line(g.failure) if g.failure else None,
                        "zoomed": g.zoomed,
                    }
                )
            grid.append({"controller": c, "cells": row_cells})
        pictures.append({"scenario": s, "rows": grid})

    return (
        _environment()
        .get_template("report.html.j2")
        .render(
            title=title,
            n_episodes=len(rows),
            n_controllers=len(controllers),
            n_scenarios=len(scenarios),
            n_users=len(users),
            seed_text=seed_text,
            n_errors=len(errors),
            links=list(links),
            pareto=pareto,
            order_text=ORDER_TEXT,
            boards=[
                ("Overall", _board(table, "all", rows)),
                *((s, _board(table, s, rows)) for s in scenarios),
            ],
            equal=equal_line(order),
            paired=_paired_rows(paired),
            scenarios=scenarios,
            heat_rows=heat_rows,
            notes=notes,
            scale=scale,
            plots=plots,
            users=users,
            gallery=pictures,
            errors=[
                {
                    "controller": r.controller,
                    "scenario": r.scenario,
                    "user": r.user,
                    "seed": r.seed,
                    "reason": (r.failure or "no reason recorded")[:2000],
                }
                for r in errors
            ],
            provenance=[line.removeprefix("- ") for line in provenance if line.strip()],
        )
    )


def _first_line(text: str | None) -> str:
    line = (text or "").strip().splitlines()[0] if text and text.strip() else ""
    return line[:200]
