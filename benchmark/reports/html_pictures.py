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
from acord_bench.reports.leaderboard import Cell
from acord_bench.sweep.store import EpisodeRow, StoredTemplate

if TYPE_CHECKING:
    from PIL import Image

    from acord_bench.scoring import Alignment

__all__ = ["aligned_density"]

BoolRaster = npt.NDArray[np.bool_]
#: What :func:`acord_bench.reports.leaderboard.summarise` returns.
Table = dict[tuple[str, str], dict[str, Cell | int]]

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
            self._cache[digest] = (_from_stored(stored) if stored is not None
                                   else f"template {digest[:12]} missing from the store")
        return self._cache[digest]


def _from_stored(stored: StoredTemplate) -> _Template | str:
    raster = stored.raster()
    if not raster.any():
        return f"scenario {stored.scenario!r} has an empty template"
    # Computed as best_alignment does, to the bit, so recorded alignments replay exactly.
    center = np.argwhere(raster).astype(np.float64).mean(axis=0)
    return _Template(raster, stored.resolution, _box(raster, MARGIN_PX),
                     (float(center[0]), float(center[1])))


def _box(mask: BoolRaster, margin: int) -> tuple[int, int, int, int]:
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    return (max(0, int(rows[0]) - margin), max(0, int(cols[0]) - margin),
            min(h, int(rows[-1]) + 1 + margin), min(w, int(cols[-1]) + 1 + margin))


def _union(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> tuple[int, ...]:
    return (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))


# -- heatmaps ---------------------------------------------------------------------------------


def aligned_density(paintings: Iterable[BoolRaster], template: BoolRaster, *,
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
        if aligned is None:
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
        return Alignment((int(shift_px[0]), int(shift_px[1])), float(angle), float(cons),
                         float(row.scores.get("coverage") or 0.0), tpl.center,
                         tpl.resolution)
    except (TypeError, ValueError):
        return None


def _heat_lut() -> npt.NDArray[np.float32]:
    import matplotlib

    return (matplotlib.colormaps[HEAT_CMAP](np.linspace(0, 1, 256))[:, :3] * 255).astype(
        np.float32)


def _heat_image(density: npt.NDArray[np.float32], template: BoolRaster,
                lut: npt.NDArray[np.float32]) -> npt.NDArray[np.uint8]:
    img = np.empty(density.shape + (3,), dtype=np.float32)
    img[:] = PAPER
    painted = density > 0
    img[painted] = lut[np.rint(density[painted] * 255).astype(np.intp)]
    img[template] = (1 - TEMPLATE_ALPHA) * img[template] + TEMPLATE_ALPHA * TEMPLATE_RED
    return img.astype(np.uint8)


def _scale_image(lut: npt.NDArray[np.float32], width: int = 240,
                 height: int = 14) -> npt.NDArray[np.uint8]:
    strip = lut[np.linspace(0, 255, width).astype(np.intp)].astype(np.uint8)
    return np.broadcast_to(strip, (height, width, 3)).copy()


# -- PNGs -------------------------------------------------------------------------------------


def _fit(img: npt.NDArray[np.uint8], box: Sequence[int], max_px: int) -> Image.Image:
    from PIL import Image

    top, left, bottom, right = box
    im = Image.fromarray(np.ascontiguousarray(img[top:bottom, left:right]))
    scale = max_px / max(im.size)
    if scale < 1:
        im = im.resize((max(1, round(im.width * scale)), max(1, round(im.height * scale))),
                       Image.Resampling.LANCZOS)
    return im


def _save(im: Image.Image, path: Path, colors: int = 96) -> tuple[int, int]:
    from PIL import Image

    # A palette PNG is several times smaller than RGB, and these pictures have few colours.
    small = im.convert("RGB").quantize(colors=colors, method=Image.Quantize.FASTOCTREE,
                                       dither=Image.Dither.NONE)
    small.save(path, optimize=True)
    return im.size


def _slug(*parts: str) -> str:
    """The file-name stem of a picture of these names (:func:`acord_bench.outputs.safe_stem`)."""
    from acord_bench.outputs import safe_stem

    return safe_stem("_".join(parts))


def _bar_plot(key: str, title: str, higher: bool, table: Table, controllers: list[str],
              scenarios: list[str], path: Path) -> tuple[int, int]:
    # Agg directly, not pyplot: no global backend or figure state.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from PIL import Image

    groups = ["all", *scenarios]
    fig = Figure(figsize=(4.4, 3.0), dpi=PLOT_DPI)
    canvas = FigureCanvasAgg(fig)
    ax = fig.subplots()
    width = 0.8 / len(groups)
    colors = ["0.35", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink",
              "tab:olive", "tab:cyan"]
    x = np.arange(len(controllers))
    for j, group in enumerate(groups):
        cells = [table.get((c, group), {}).get(key) for c in controllers]
        means = np.array([c.mean if c is not None else math.nan for c in cells])
        err = np.array([[_nan0(c.mean - c.low), _nan0(c.high - c.mean)] if c is not None
                        else [0.0, 0.0] for c in cells]).T
        ax.bar(x + (j - (len(groups) - 1) / 2) * width, np.nan_to_num(means), width,
               yerr=err, capsize=2, color=colors[j % len(colors)],
               label="overall" if group == "all" else plot_text(group), error_kw={"lw": 0.8})
    ax.set_xticks(x, [plot_text(c) for c in controllers], fontsize=8,
                  rotation=20 if len(controllers) > 4 else 0)
    ax.tick_params(axis="y", labelsize=8)
    ax.set_title(f"{title} ({'higher' if higher else 'lower'} is better)", fontsize=9)
    # Every metric is non-negative and the shares end at 1; with few seeds the t interval
    # can be far wider than that, and would otherwise squash the bars. The table has it.
    top = ax.get_ylim()[1]
    means = [table[(c, g)][key].mean for g in groups for c in controllers if (c, g) in table]
    finite = [m for m in means if not math.isnan(m)]
    if key in _SHARES:
        top = 1.05
    elif finite:
        top = min(top, 2.0 * max(finite) or 1.0)
    ax.set_ylim(0, top)
    ax.legend(fontsize=7, frameon=False, loc="upper center", bbox_to_anchor=(0.5, -0.1),
              ncols=len(groups))
    ax.grid(axis="y", color="0.9", lw=0.6)
    ax.set_axisbelow(True)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    fig.tight_layout()
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    return _save(Image.fromarray(rgba[..., :3]), path, colors=64)


#: Metrics that are shares, in [0, 1].
_SHARES = frozenset(m.name for m in METRICS if m.share)


def _nan0(x: float) -> float:
    return 0.0 if math.isnan(x) else max(0.0, x)
