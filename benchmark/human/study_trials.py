"""A study folder's recorded trials, read back for the report and the exports: each trial's
recording, scores and painting (:func:`load_trials`), and the check that the trials can be
compared (:func:`check_study`)."""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.errors import BadArgumentError, ConfigFileError
from acord_bench.scenarios.recorded_user import Recording, load_recording


@dataclass
class Trial:
    participant: str
    controller: str
    scenario: str
    folder: Path
    recording: Recording
    scores: dict[str, Any]
    paint: np.ndarray
    template: np.ndarray


def _score(rec: Recording, source: Path, key: str) -> float:
    value = rec.scores.get(key, "missing")
    if value is None:  # a NaN score, as strict JSON writes it
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigFileError(source, f"scores.{key}", f"must be a number or null, got {value!r}")
    return float(value)


def _painting(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """The trial's painting and template (``paint.npz``), or the file's error."""
    path = folder / "paint.npz"
    if not path.is_file():
        raise ConfigFileError(
            path, None, "no such file (every trial folder has one: was the trial copied whole?)"
        )
    try:
        with np.load(path, allow_pickle=False) as npz:  # a pickle in it never runs
            paint, template = npz["paint"], npz["template"]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise ConfigFileError(path, None, f"cannot be read as a painting ({exc})") from None
    if paint.ndim != 2 or paint.shape != template.shape or paint.size == 0:
        raise ConfigFileError(
            path,
            "paint",
            f"must be a 2-D raster of the template's shape {template.shape}, got {paint.shape}",
        )
    return paint.astype(bool), template.astype(bool)


def load_trials(study_dir: str | Path) -> list[Trial]:
    """Every scored trial (practice runs left out) under ``study_dir``; a damaged file is its
    own error, naming it."""
    trials = []
    for rec_path in sorted(Path(study_dir).glob("*/*/recording.json")):
        folder = rec_path.parent
        if folder.name.startswith("practice-"):
            continue
        rec = load_recording(rec_path)
        scores = {key: _score(rec, rec_path, key) for key in ("coverage", "consistency")}
        paint, template = _painting(folder)
        trials.append(
            Trial(
                rec.participant or folder.parent.name,
                rec.controller,
                Path(rec.scenario).stem,
                folder,
                rec,
                scores,
                paint,
                template,
            )
        )
    return trials


def check_study(study_dir: str | Path) -> list[Trial]:
    """The study's trials, or a :class:`BadArgumentError` saying why there are none."""
    folder = Path(study_dir)
    if not folder.is_dir():
        raise BadArgumentError(
            f"{folder} is not a folder; give the --out folder of acord-bench study"
        )
    trials = load_trials(folder)
    if not trials:
        raise BadArgumentError(
            f"{folder} holds no study trials (<participant>/<NN>-<controller>-<scenario>/"
            "recording.json; practice runs do not count): give the --out folder of "
            "acord-bench study, after at least one trial"
        )
    _check_comparable(trials)
    return trials


def _check_comparable(trials: list[Trial]) -> None:
    """Refuse what would pool unlike trials: protocols mixed, one person's trial twice
    (a copied folder), two shapes under one name."""
    protocols = sorted({t.recording.protocol for t in trials})
    if len(protocols) > 1:
        raise BadArgumentError(
            f"the study mixes protocols {', '.join(map(repr, protocols))}; "
            "trials of different protocols are never pooled: report each "
            "protocol's study folder on its own"
        )
    seen: dict[tuple[str, str, str], Trial] = {}
    shapes: dict[str, Trial] = {}
    for t in trials:
        key = (t.participant, t.scenario, t.controller)
        if key in seen:
            raise BadArgumentError(
                f"{seen[key].folder} and {t.folder} are both {t.participant}'s {t.controller} "
                f"on {t.scenario}; a trial counted twice would weigh double: keep one (a "
                "copied participant folder?)"
            )
        seen[key] = t
        first = shapes.setdefault(t.scenario, t)
        if not np.array_equal(first.template, t.template):
            raise BadArgumentError(
                f"{first.folder} and {t.folder} are two different shapes "
                f"both called {t.scenario!r}; rename one scenario file"
            )


def _fmt(x: float | None, digits: int = 3) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{x:.{digits}f}"
