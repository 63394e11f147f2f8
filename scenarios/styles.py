"""The shared style definition (``styles.toml``): six presets and the two style axes."""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

from acord_bench.errors import ConfigFileError, UnknownNameError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


@dataclass(frozen=True)
class Style:
    """A painting style: press depth (m, into the paper) and pitch (rad) of the brush."""

    name: str
    press: float
    pitch: float

    @property
    def height_mm(self) -> float:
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


@lru_cache(maxsize=1)
def load_styles() -> StyleSpace:
    source = "styles.toml (built-in)"
    text = resources.files("acord_bench.scenarios").joinpath("styles.toml").read_text("utf-8")
    raw = tomllib.loads(text)
    try:
        axes = raw["axes"]
        press_range = tuple(v / 1000.0 for v in axes["height_mm"])
        pitch_range = tuple(math.radians(v) for v in axes["pitch_deg"])
        presets = tuple(
            Style(s["name"], s["height_mm"] / 1000.0, math.radians(s["pitch_deg"]))
            for s in raw["style"]
        )
    except (KeyError, TypeError) as exc:
        raise ConfigFileError(source, str(exc), "missing or malformed") from exc
    return StyleSpace(presets, press_range, pitch_range)  # type: ignore[arg-type]
