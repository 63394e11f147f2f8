"""One episode's files: ``painting.png``, ``style.png``, ``scores.json``, ``trace.csv``,
``paint.npz``."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from acord_bench.jsonable import to_jsonable

if TYPE_CHECKING:  # the record's type only: writing its files runs no episode
    from acord_bench.rollout import EpisodeRecord


#: The files :func:`write_episode` may write, in the order ``acord-bench episode`` lists them.
EPISODE_FILES = ("painting.png", "style.png", "scores.json", "trace.csv", "paint.npz")


def write_episode(record: EpisodeRecord, out: str | Path) -> list[str]:
    """Write the episode's files to ``out`` and return their names. One this episode has no
    content for (no painting without paint, no style plot of an episode that took no step)
    is removed where an earlier episode left it, so the folder holds this episode alone."""
    from acord_bench.reports.plots import plot_episode
    from acord_bench.scenarios.render import painting_image, save_png

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = ["scores.json", "trace.csv"]
    if record.paint is not None and record.template is not None:
        save_png(painting_image(record.paint, record.template), out / "painting.png")
        np.savez_compressed(out / "paint.npz", paint=record.paint, template=record.template)
        written += ["painting.png", "paint.npz"]
    summary = {
        "controller": record.controller,
        "scenario": record.scenario,
        "user": record.user,
        "seed": record.seed,
        **record.scores,
        "config": record.config,
    }
    (out / "scores.json").write_text(
        json.dumps(to_jsonable(summary), indent=2) + "\n", encoding="utf-8"
    )
    write_trace_csv(record.trace, out / "trace.csv")
    if len(record.trace.get("t", ())):
        plot_episode(record, out / "style.png")
        written.append("style.png")
    for name in EPISODE_FILES:
        if name not in written:
            (out / name).unlink(missing_ok=True)  # an earlier episode's, not this one's
    return [name for name in EPISODE_FILES if name in written]


def write_trace_csv(trace: dict[str, np.ndarray], path: Path) -> None:
    columns: list[tuple[str, np.ndarray]] = []
    for name, values in trace.items():
        values = np.asarray(values)
        if values.ndim == 1:
            columns.append((name, values))
        else:
            columns.extend((f"{name}_{j}", values[:, j]) for j in range(values.shape[1]))
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow([c for c, _ in columns])
        for row in zip(*(v for _, v in columns)):
            writer.writerow([f"{x:.6g}" if isinstance(x, (float, np.floating)) else x for x in row])
