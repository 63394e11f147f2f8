"""The shared style definition (``data/styles.toml``): six presets and the two style axes."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Annotated, ClassVar

import numpy as np
from pydantic import AfterValidator

from acord_bench import tomlfile
from acord_bench.errors import UnknownNameError


@dataclass(frozen=True)
class Style:
    """A painting style: press depth (m, into the paper) and pitch (rad) of the brush."""

    name: str
    press: float
    pitch: float

    @property
    def press_mm(self) -> float:
        return self.press * 1000.0

    @property
    def pitch_deg(self) -> float:
        return math.degrees(self.pitch)

    def as_array(self) -> np.ndarray:
        return np.array([self.press, self.pitch])


@dataclass(frozen=True)
class StyleSpace:
    """The presets and the physical range of each axis (press in m, pitch in rad)."""

    presets: tuple[Style, ...]
    press_range: tuple[float, float]
    pitch_range: tuple[float, float]

    def names(self) -> list[str]:
        return [s.name for s in self.presets]

    def get(self, name: str) -> Style:
        for s in self.presets:
            if s.name == name:
                return s
        raise UnknownNameError("style", name, self.names())

    def normalise(self, press_pitch: np.ndarray) -> np.ndarray:
        """Physical (press, pitch) -> 0..1 along each axis's range (not clipped)."""
        lo = np.array([self.press_range[0], self.pitch_range[0]])
        hi = np.array([self.press_range[1], self.pitch_range[1]])
        return (np.asarray(press_pitch, dtype=float) - lo) / (hi - lo)

    def denormalise(self, unit: np.ndarray) -> np.ndarray:
        lo = np.array([self.press_range[0], self.pitch_range[0]])
        hi = np.array([self.press_range[1], self.pitch_range[1]])
        return lo + np.asarray(unit, dtype=float) * (hi - lo)

    def preset_array(self) -> np.ndarray:
        """(6, 2) physical (press, pitch) of the presets."""
        return np.array([s.as_array() for s in self.presets])


# ---- the file's schema ------------------------------------------------------------------------


def _check_range(value: list[float]) -> list[float]:
    if not value[0] < value[1]:
        raise tomlfile.fail(f"must be [low, high] with low < high, got {value!r}")
    return value


Range = Annotated[tomlfile.Pair, AfterValidator(_check_range)]


class AxesTable(tomlfile.FileModel):
    """The physical range of each style axis."""

    renamed: ClassVar[dict[str, str]] = {"height_mm": "press_mm"}

    press_mm: Range
    pitch_deg: Range


class StyleTable(tomlfile.FileModel):
    """One preset: ``name``, ``press_mm`` (depth into the paper) and ``pitch_deg``."""

    renamed: ClassVar[dict[str, str]] = {"height_mm": "press_mm"}

    name: tomlfile.Name
    press_mm: tomlfile.Number
    pitch_deg: tomlfile.Number


def _check_presets(value: list[StyleTable]) -> list[StyleTable]:
    if not value:
        raise tomlfile.fail("needs at least one [[style]]")
    seen: set[str] = set()
    for i, s in enumerate(value):
        if s.name in seen:
            raise tomlfile.fail(f"a second style named {s.name!r}", i, "name")
        seen.add(s.name)
    return value


class StylesFile(tomlfile.FileModel):
    """``styles.toml``: an ``[axes]`` table and one ``[[style]]`` per preset."""

    entry: ClassVar[str] = "table"

    axes: AxesTable
    style: Annotated[list[StyleTable], AfterValidator(_check_presets)]


@lru_cache(maxsize=1)
def load_styles() -> StyleSpace:
    """The built-in style definition, ``styles.toml``."""
    path = resources.files("acord_bench.scenarios") / "data" / "styles.toml"
    f = tomlfile.read_file(StylesFile, path, source="data/styles.toml (built-in)")
    press_range = tuple(v / 1000.0 for v in f.axes.press_mm)
    pitch_range = tuple(math.radians(v) for v in f.axes.pitch_deg)
    presets = tuple(Style(s.name, s.press_mm / 1000.0, math.radians(s.pitch_deg)) for s in f.style)
    return StyleSpace(presets, press_range, pitch_range)  # type: ignore[arg-type]
