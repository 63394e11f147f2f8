"""The HTML report's page: what :func:`acord_bench.reports.html.write_report` has drawn and
measured, made into the page's content (the leaderboard boards, the heatmap grid, the gallery,
the paired comparisons, as plain text and numbers) and rendered through the Jinja2 template
``templates/report.html.j2`` (its CSS ``templates/report.css``) with autoescaping, so every
name is escaped by Jinja2."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING

from acord_bench.metrics import BY_NAME, Metric
from acord_bench.reports.leaderboard import ORDER_TEXT, equal_line, ranking
from acord_bench.reports.ranking import OVERALL, Cell, Ranking, SummaryTable
from acord_bench.stats import PairedComparison
from acord_bench.store import EpisodeRow

if TYPE_CHECKING:
    import jinja2
    import markupsafe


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


def _board(table: SummaryTable, scenario: str, rows: Sequence[EpisodeRow]) -> _Board:
    order = ranking(table, rows, scenario)
    metrics = order.metrics
    best: dict[str, float] = {}
    for metric in metrics:
        # the best of the ranked controllers (a reference is not in the running)
        means = [table[(c, scenario)].cells[metric.name].mean for c in order.ranked]
        means = [m for m in means if not math.isnan(m)]
        if means:
            best[metric.name] = min(means, key=metric.shortfall)
    out = []
    for c in order.order:
        entry = table[(c, scenario)]
        ref = c in order.references
        notes = []
        if entry.errors:
            notes.append(f"{entry.errors} could not run")
        if entry.task_failures:
            notes.append(f"{entry.task_failures} failed")
        episodes = f"{entry.episodes}" + (f" ({', '.join(notes)})" if notes else "")
        cells = []
        for key in (m.name for m in metrics):
            cell = entry.cells[key]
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
class GalleryItem:
    """One gallery thumbnail (``rel``: its PNG, relative to the page; None: no painting)."""

    rel: str | None
    size: tuple[int, int]
    label: str
    failure: str | None
    zoomed: bool = False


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


def render_page(
    title: str,
    provenance: list[str],
    rows: list[EpisodeRow],
    table: SummaryTable,
    order: Ranking,
    scenarios: list[str],
    users: list[str],
    heat: dict[tuple[str, str], tuple[str, tuple[int, int], int]],
    scale: tuple[str, tuple[int, int]],
    plots: list[tuple[str, tuple[int, int], str]],
    gallery: dict[tuple[str, str, str], GalleryItem],
    errors: list[EpisodeRow],
    notes: list[str],
    paired: Sequence[PairedComparison] = (),
    links: Sequence[tuple[str, str]] = (),
    pareto: tuple[str, tuple[int, int]] | None = None,
) -> str:
    """The page's HTML: ``write_report``'s pictures (relative paths and pixel sizes) and
    notes, with the tables made from ``table`` and ``order``."""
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
                    f"{entry.errors} of {entry.episodes} episodes could not run"
                    if entry and entry.errors
                    else "no template or no stored painting"
                )
                cells.append({"rel": None, "why": why})
                continue
            rel, size, n = heat[(c, s)]
            cons = entry.cells.get("consistency") if entry else None
            cells.append(
                {
                    "rel": rel,
                    "size": size,
                    "alt": f"{c} on {s}: aligned paintings",
                    "scenario": s,
                    "n": n,
                    "consistency": cons.fmt() if cons is not None else None,
                }
            )
        overall = table[(c, OVERALL)].cells["consistency"]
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
                ("Overall", _board(table, OVERALL, rows)),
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
