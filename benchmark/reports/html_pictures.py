"""The pictures of the HTML report: templates, aligned density heatmaps, PNGs, bar plots.

:mod:`acord_bench.reports.html` builds the page around these. Made from store rows and the
store's templates alone: nothing here builds a world or runs an episode.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from acord_bench.metrics import METRICS
from acord_bench.outputs import plot_text
from acord_bench.reports.ranking import OVERALL, Cell, Ranking, SummaryTable
from acord_bench.store import EpisodeRow, StoredTemplate

if TYPE_CHECKING:
    from PIL import Image

    from acord_bench.scoring import Alignment

__all__ = ["aligned_density"]

BoolRaster = npt.NDArray[np.bool_]

#: Around the template's bounding box, in pixels: 12 mm at 0.5 mm/px, twice the alignment
#: search radius, so offset paintings still show whole in the frame.
MARGIN_PX = 24
HEAT_PX = 300
THUMB_PX = 220
PLOT_DPI = 90

PAPER = (250, 248, 240)
TEMPLATE_RED = np.array([220, 30, 30], dtype=np.float32)
#: The template line is blended, not painted over, so the density under it stays readable.
TEMPLATE_ALPHA = 0.7
#: A sequential map without red, so the red template line stays legible on top of it;
#: reversed so the pixels every painting agrees on are the darkest, stray strokes faint.
HEAT_CMAP = "viridis_r"


# -- templates --------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Template:
    raster: BoolRaster
    resolution: float
    box: tuple[int, int, int, int]  # top, left, bottom, right (exclusive), margin included
    center: tuple[float, float]  # the centroid best_alignment rotates about


class _Templates:
    """The stored templates, decoded once each; a scenario's is its episodes' template."""

    def __init__(self, stored: Mapping[str, StoredTemplate], rows: Sequence[EpisodeRow]) -> None:
        self._stored = stored
        self._cache: dict[str, _Template | str] = {}
        self._by_scenario: dict[str, str | None] = {}
        for row in rows:
            if row.status == "ok" and row.template_digest is not None:
                self._by_scenario.setdefault(row.scenario, row.template_digest)
            else:
                self._by_scenario.setdefault(row.scenario, None)

    def get(self, scenario: str) -> _Template | str:
        """The template of ``scenario``'s episodes, or why there is none."""
        digest = self._by_scenario.get(scenario)
        if digest is None:
            return "no template stored with its episodes (a store from before templates)"
        if digest not in self._cache:
            stored = self._stored.get(digest)
            self._cache[digest] = (
                _from_stored(stored)
                if stored is not None
                else f"template {digest[:12]} missing from the store"
            )
        return self._cache[digest]


def _from_stored(stored: StoredTemplate) -> _Template | str:
    raster = stored.raster()
    if not raster.any():
        return f"scenario {stored.scenario!r} has an empty template"
    # Computed as best_alignment does, to the bit, so recorded alignments replay exactly.
    center = np.argwhere(raster).astype(np.float64).mean(axis=0)
    return _Template(
        raster, stored.resolution, _box(raster, MARGIN_PX), (float(center[0]), float(center[1]))
    )


def _box(mask: BoolRaster, margin: int) -> tuple[int, int, int, int]:
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    return (
        max(0, int(rows[0]) - margin),
        max(0, int(cols[0]) - margin),
        min(h, int(rows[-1]) + 1 + margin),
        min(w, int(cols[-1]) + 1 + margin),
    )


def _union(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> tuple[int, ...]:
    return (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))


# -- heatmaps ---------------------------------------------------------------------------------


def aligned_density(
    paintings: Iterable[BoolRaster],
    template: BoolRaster,
    *,
    window: tuple[int, int, int, int] | None = None,
    resolution: float,
    recorded: Iterable[Alignment | None] | None = None,
) -> tuple[npt.NDArray[np.float32], list[float]]:
    """Mean of the paintings, each moved by its best alignment onto ``template``.

    ``recorded`` may give, per painting, the alignment its episode was scored with (or
    None). One is used only if it reproduces its consistency exactly on this template; any
    other painting gets a fresh search, so a stale record cannot bend the picture.

    Returns the density (share of paintings covering each pixel after alignment, in [0, 1])
    and each painting's consistency. With no paintings the density is all zeros. With
    ``window`` (it must hold the whole template) the density is computed only there.
    """
    from acord_bench.scoring import align_painting, best_alignment

    total = np.zeros(template.shape, dtype=np.uint32)
    n_template = int(np.count_nonzero(template))
    hints = iter(recorded) if recorded is not None else None
    scores = []
    for paint in paintings:
        hint = next(hints, None) if hints is not None else None
        if not paint.any():
            scores.append(0.0)  # nothing to move; the count still includes it
            continue
        aligned = None
        if hint is not None:
            aligned = align_painting(paint, hint, template.shape, window)
            got = np.count_nonzero(aligned & template) / n_template
            if abs(got - hint.consistency) > 1e-9:
                aligned = None
        if aligned is None or hint is None:  # no hint, or one that does not score as recorded
            hint = best_alignment(paint, template, resolution=resolution)
            aligned = align_painting(paint, hint, template.shape, window)
        scores.append(hint.consistency)
        total += aligned
    n = max(len(scores), 1)
    return (total / n).astype(np.float32), scores


def _recorded_alignment(row: EpisodeRow, tpl: _Template) -> Alignment | None:
    """The alignment the runner scored ``row`` with, rebuilt from its scores."""
    from acord_bench.scoring import Alignment

    shift, angle = row.scores.get("alignment_shift_mm"), row.scores.get("alignment_angle_deg")
    cons = row.scores.get("consistency")
    if shift is None or angle is None or cons is None or len(shift) != 2:
        return None
    try:
        shift_px = tuple(round(float(v) / 1000.0 / tpl.resolution) for v in shift)
        return Alignment(
            (int(shift_px[0]), int(shift_px[1])),
            float(angle),
            float(cons),
            float(row.scores.get("coverage") or 0.0),
            tpl.center,
            tpl.resolution,
        )
    except (TypeError, ValueError):
        return None


def _heat_lut() -> npt.NDArray[np.float32]:
    import matplotlib

    return (matplotlib.colormaps[HEAT_CMAP](np.linspace(0, 1, 256))[:, :3] * 255).astype(np.float32)


def _heat_image(
    density: npt.NDArray[np.float32], template: BoolRaster, lut: npt.NDArray[np.float32]
) -> npt.NDArray[np.uint8]:
    img = np.empty(density.shape + (3,), dtype=np.float32)
    img[:] = PAPER
    painted = density > 0
    img[painted] = lut[np.rint(density[painted] * 255).astype(np.intp)]
    img[template] = (1 - TEMPLATE_ALPHA) * img[template] + TEMPLATE_ALPHA * TEMPLATE_RED
    return img.astype(np.uint8)


def _scale_image(
    lut: npt.NDArray[np.float32], width: int = 240, height: int = 14
) -> npt.NDArray[np.uint8]:
    strip = lut[np.linspace(0, 255, width).astype(np.intp)].astype(np.uint8)
    return np.broadcast_to(strip, (height, width, 3)).copy()


# -- PNGs -------------------------------------------------------------------------------------


def _fit(img: npt.NDArray[np.uint8], box: Sequence[int], max_px: int) -> Image.Image:
    from PIL import Image

    top, left, bottom, right = box
    im = Image.fromarray(np.ascontiguousarray(img[top:bottom, left:right]))
    scale = max_px / max(im.size)
    if scale < 1:
        im = im.resize(
            (max(1, round(im.width * scale)), max(1, round(im.height * scale))),
            Image.Resampling.LANCZOS,
        )
    return im


def _save(im: Image.Image, path: Path, colors: int = 96) -> tuple[int, int]:
    from PIL import Image

    # A palette PNG is several times smaller than RGB, and these pictures have few colours.
    small = im.convert("RGB").quantize(
        colors=colors, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE
    )
    small.save(path, optimize=True)
    return im.size


def _slug(*parts: str) -> str:
    """The file-name stem of a picture of these names (:func:`acord_bench.outputs.safe_stem`)."""
    from acord_bench.outputs import safe_stem

    return safe_stem("_".join(parts))


def _figure(width: float, height: float, dpi: int = PLOT_DPI):  # noqa: ANN202 - matplotlib
    # Agg directly, not pyplot: no global backend or figure state.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=dpi)
    return fig, FigureCanvasAgg(fig)


def _png(fig, canvas, path: Path) -> tuple[int, int]:  # noqa: ANN001 - matplotlib objects
    from PIL import Image

    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    return _save(Image.fromarray(rgba[..., :3]), path, colors=64)


def zoomed_limits(
    lows: Sequence[float], highs: Sequence[float], means: Sequence[float], *, share: bool = False
) -> tuple[float, float]:
    """An axis range fitted to the data: every mean, and the intervals as far as they stay
    within twice the means' spread beyond them (a two-seed t interval can be far wider than
    the data and would flatten it). A share's axis ends within half a margin of [0, 1]
    (markers at 0 or 1 stay whole); values at 0.98-1.00 are shown as that, never as 0-1."""
    finite = [m for m in means if math.isfinite(m)]
    if not finite:
        return (0.0, 1.0)
    lo, hi = min(finite), max(finite)
    spread = max(hi - lo, 1e-3 * max(1.0, abs(hi)), 1e-6)
    ends = [v for v in (*lows, *highs) if math.isfinite(v)]
    lo = min([lo, *(v for v in ends if v >= lo - 2 * spread)])
    hi = max([hi, *(v for v in ends if v <= hi + 2 * spread)])
    pad = 0.08 * max(hi - lo, spread)
    lo, hi = lo - pad, hi + pad
    if share:
        lo, hi = max(lo, -pad / 2), min(hi, 1.0 + pad / 2)
    return (lo, hi)


def _cell(table: SummaryTable, group: tuple[str, str], metric: str) -> Cell | None:
    """``metric``'s cell in ``group`` of ``table`` (None where the group or metric is not in it)."""
    entry = table.get(group)
    return None if entry is None else entry.cells.get(metric)


def _ci(cell: Cell | None) -> tuple[float, float, float]:
    """(mean, low, high) of a cell, the interval collapsed onto the mean where there is none."""
    if cell is None or math.isnan(cell.mean):
        return (math.nan, math.nan, math.nan)
    if math.isnan(cell.low):
        return (cell.mean, cell.mean, cell.mean)
    return (cell.mean, cell.low, cell.high)


def _metric_plot(
    key: str,
    title: str,
    better: str,
    table: SummaryTable,
    controllers: list[str],
    scenarios: list[str],
    path: Path,
    references: frozenset[str] | set[str] = frozenset(),
) -> tuple[int, int]:
    """One metric per controller (overall and per scenario): the mean and its 95% interval as
    a point with whiskers, on an axis zoomed to the data (a bar would have to start at 0).
    References (controllers that take no input) are drawn hollow and named so."""
    fig, canvas = _figure(4.4, 3.0)
    ax = fig.subplots()
    groups = [OVERALL, *scenarios]
    width = 0.7 / len(groups)
    colors = [
        "0.25",
        "tab:orange",
        "tab:green",
        "tab:purple",
        "tab:brown",
        "tab:pink",
        "tab:olive",
        "tab:cyan",
    ]
    x = np.arange(len(controllers))
    share = key in _SHARES
    # A score that is never negative (every metric here) is not drawn below 0: a t interval
    # that reaches there is the normal approximation's, not the data's.
    all_means = [_ci(entry.cells.get(key))[0] for entry in table.values()]
    floor = 0.0 if all(m >= 0 for m in all_means if not math.isnan(m)) else -math.inf
    lows, highs, means = [], [], []
    for j, group in enumerate(groups):
        for i, c in enumerate(controllers):
            mean, low, high = _ci(_cell(table, (c, group), key))
            if math.isnan(mean):
                continue
            low = max(low, floor)
            if share:
                low, high = max(low, 0.0), min(high, 1.0)
            lows.append(low)
            highs.append(high)
            means.append(mean)
            hollow = c in references
            color = colors[j % len(colors)]
            ax.errorbar(
                i + (j - (len(groups) - 1) / 2) * width,
                mean,
                yerr=[[mean - low], [high - mean]],
                fmt="o",
                ms=5,
                capsize=2,
                lw=0.9,
                color=color,
                mfc="white" if hollow else color,
                label=("overall" if group == OVERALL else plot_text(group)) if i == 0 else None,
            )
    ax.set_xticks(
        x,
        [plot_text(c) + ("\n(reference)" if c in references else "") for c in controllers],
        fontsize=8,
        rotation=20 if len(controllers) > 4 else 0,
    )
    ax.set_xlim(-0.5, len(controllers) - 0.5)
    ax.set_ylim(*zoomed_limits(lows, highs, means, share=share))
    ax.tick_params(axis="y", labelsize=8)
    ax.set_title(f"{title} ({better})", fontsize=9)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(
            fontsize=7,
            frameon=False,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.16),
            ncols=len(groups),
        )
    ax.grid(axis="y", color="0.9", lw=0.6)
    ax.set_axisbelow(True)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    fig.tight_layout()
    return _png(fig, canvas, path)


def pareto_plot(
    table: SummaryTable, order: Ranking, path: Path, *, title: str, dpi: int = 100
) -> tuple[int, int]:
    """Control (intent error) against task reliability: consistency, and the centre-line
    error, one panel each; every controller's overall mean with its 95% intervals on both
    axes, the panel's Pareto front joined and its members filled, the references (no input)
    grey diamonds, shown and not on any front. Axes zoomed to the data; better is up and to
    the left in both panels (the centre-line axis is reversed)."""
    from acord_bench.metrics import BY_NAME
    from acord_bench.reports.ranking import CONTROL, RELIABILITY, pareto_layers

    fig, canvas = _figure(10.0, 4.2, dpi)
    axes = fig.subplots(1, 2)
    control = BY_NAME[CONTROL]
    palette = [
        "tab:blue",
        "tab:orange",
        "tab:green",
        "tab:purple",
        "tab:brown",
        "tab:pink",
        "tab:olive",
        "tab:cyan",
        "tab:red",
    ]
    ranked = order.ranked
    colour = {c: palette[i % len(palette)] for i, c in enumerate(ranked)}
    for ax, key in zip(axes, RELIABILITY):
        metric = BY_NAME[key]
        pts = {
            c: (_ci(_cell(table, (c, OVERALL), CONTROL)), _ci(_cell(table, (c, OVERALL), key)))
            for c in order.order
        }
        front = {
            c
            for c, layer in pareto_layers(
                {c: (pts[c][0][0], pts[c][1][0]) for c in ranked},
                (control.higher_is_better, metric.higher_is_better),
            ).items()
            if layer == 1
        }
        xs, ys = [], []
        for c in order.order:
            (x, xl, xh), (y, yl, yh) = pts[c]
            if math.isnan(x) or math.isnan(y):
                continue
            # both axes' scores are never negative (see _metric_plot)
            xl, yl = max(xl, 0.0), max(yl, 0.0)
            if metric.share:
                yl, yh = max(yl, 0.0), min(yh, 1.0)
            xs += [x, xl, xh]
            ys += [y, yl, yh]
            ref = c in order.references
            col = "0.45" if ref else colour[c]
            ax.errorbar(
                x,
                y,
                xerr=[[x - xl], [xh - x]],
                yerr=[[y - yl], [yh - y]],
                fmt="D" if ref else "o",
                ms=6 if ref else 7,
                capsize=2,
                lw=0.9,
                color=col,
                mfc=col if (c in front or ref) else "white",
                zorder=3,
            )
            ax.annotate(
                plot_text(c) + (" (reference, no input)" if ref else ""),
                (x, y),
                xytext=(6, 5),
                textcoords="offset points",
                fontsize=7.5,
                color=col,
            )
        line = sorted((pts[c][0][0], pts[c][1][0]) for c in front)
        if len(line) > 1:
            ax.plot(*zip(*line), color="0.3", lw=1.0, ls="--", zorder=2, label="Pareto front")
        elif line:
            ax.plot(*line[0], alpha=0, label="Pareto front: one controller")
        means_x = [pts[c][0][0] for c in order.order]
        means_y = [pts[c][1][0] for c in order.order]
        ax.set_xlim(*zoomed_limits(xs, xs, means_x))
        lo, hi = zoomed_limits(ys, ys, means_y, share=metric.share)
        ax.set_ylim((hi, lo) if not metric.higher_is_better else (lo, hi))
        ax.set_xlabel(f"{control.title} ({control.unit}, lower is better)", fontsize=8)
        better = "higher is better" if metric.higher_is_better else "lower is better; axis reversed"
        ax.set_ylabel(f"{metric.title} ({metric.unit}, {better})", fontsize=8)
        ax.tick_params(labelsize=7.5)
        ax.grid(color="0.92", lw=0.6)
        ax.set_axisbelow(True)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, frameon=False, loc="lower right")
        for side in ("top", "right"):
            ax.spines[side].set_visible(False)
    fig.suptitle(
        plot_text(f"Control against task reliability, {title}") + "\n"
        "overall means with 95% CIs over seeds; filled: on the panel's Pareto front; "
        "grey diamond: reference; better is up and to the left",
        fontsize=8.5,
    )
    fig.tight_layout()
    return _png(fig, canvas, path)


#: Metrics that are shares, in [0, 1].
_SHARES = frozenset(m.name for m in METRICS if m.share)


def _nan0(x: float) -> float:
    return 0.0 if math.isnan(x) else max(0.0, x)
