"""Personas: how a simulated person perceives, reacts and moves.

The fields and what each does are described in :mod:`acord_bench.scenarios.simulated_user`.
Noises are in normalised style units (each style axis's range in ``styles.toml`` mapped onto
0..1) unless a field says otherwise. The built-in personas are in ``data/personas.toml``, one
table per persona; a user file names one or gives the fields inline
(:mod:`acord_bench.scenarios.users`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from pydantic import create_model

from acord_bench import tomlfile


@dataclass(frozen=True)
class Persona:
    """How a simulated person perceives, reacts and moves (noises in normalised style units).

    The operator model is McRuer's crossover model made intermittent (see
    :mod:`acord_bench.scenarios.simulated_user`); ``data/personas.toml`` gives each built-in
    value with its source.
    """

    name: str = "ideal"
    description: str = ""
    perception_noise: float = 0.0  # std of the perceived style, normalised units
    perception_delay: float = 0.15  # s between the brush doing something and the user seeing it
    effective_delay: float = 0.25  # McRuer's tau_e: s from the brush's state to the hand's act
    reaction_time: float = 0.4  # s between a change of the request and acting on it
    crossover: float = 4.0  # McRuer's crossover frequency omega_c, rad/s
    correction_gain: float = 1.15  # share of the predicted error one submovement removes
    error_threshold: float = 0.03  # predicted error (normalised) that triggers a submovement
    refractory: float = 0.3  # s at least between the starts of two submovements
    motor_noise: float = 0.0  # std of a submovement's size, as a fraction of it
    dead_zone: float = 0.05  # joystick deflections below this read as zero (device)
    lapse_rate: float = 0.0  # attention lapses started per second
    lapse_duration: float = 0.5  # s each lapse lasts
    p_repeat: float = 0.0  # laggy: repeats the previous action with this probability
    p_noise: float = 0.0  # noisy: replaces the action with a uniformly random one
    slider_speed: float = 0.8  # fastest slider move, slider travel per second
    width_weber: float = 0.10  # JND of the stroke's width, a fraction of it (Weber fraction)
    tilt_jnd_deg: float = 1.2  # JND of the brush's visible tilt, degrees
    glance_interval: float = 0.3  # s between two looks at the stroke (0: every step)

    def __post_init__(self) -> None:
        for key, attr, lo, hi in PERSONA_FIELDS:
            problem = tomlfile.range_problem(getattr(self, attr), lo, hi)
            if problem:
                raise ValueError(f"persona {self.name!r}: {key} {problem}")
        if self.effective_delay < self.perception_delay:
            raise ValueError(
                f"persona {self.name!r}: effective_delay_s ({self.effective_delay}) "
                f"includes the perception delay ({self.perception_delay}), so it "
                "cannot be shorter"
            )


#: (file key, attribute, lowest, highest allowed) for every numeric persona field.
PERSONA_FIELDS: tuple[tuple[str, str, float, float], ...] = (
    ("perception_noise", "perception_noise", 0.0, 1.0),
    ("perception_delay_s", "perception_delay", 0.0, 5.0),
    ("effective_delay_s", "effective_delay", 0.0, 5.0),
    ("reaction_time_s", "reaction_time", 0.0, 5.0),
    ("crossover_rad_s", "crossover", 0.1, 50.0),
    ("correction_gain", "correction_gain", 0.1, 3.0),
    ("error_threshold", "error_threshold", 0.0, 1.0),
    ("refractory_s", "refractory", 0.0, 5.0),
    ("motor_noise", "motor_noise", 0.0, 1.0),
    ("dead_zone", "dead_zone", 0.0, 0.99),
    ("lapse_rate_per_s", "lapse_rate", 0.0, 10.0),
    ("lapse_duration_s", "lapse_duration", 0.0, 10.0),
    ("p_repeat", "p_repeat", 0.0, 1.0),
    ("p_noise", "p_noise", 0.0, 1.0),
    ("slider_speed_per_s", "slider_speed", 1e-6, 100.0),
    ("width_weber", "width_weber", 0.0, 1.0),
    ("tilt_jnd_deg", "tilt_jnd_deg", 0.0, 20.0),
    ("glance_interval_s", "glance_interval", 0.0, 5.0),
)


# ---- the file's schema ------------------------------------------------------------------------

#: The fields of a persona table: each optional, a file key of PERSONA_FIELDS in its range.
_TABLE_FIELDS: dict[str, Any] = {
    "name": (tomlfile.Name | None, None),
    "description": (str | None, None),
    **{key: (tomlfile.between(lo, hi) | None, None) for key, _, lo, hi in PERSONA_FIELDS},
}

#: A table of ``personas.toml``: every field optional (absent: the default, or the base's).
PersonaTable: type[tomlfile.FileModel] = create_model(
    "PersonaTable",
    __base__=tomlfile.FileModel,
    __doc__="One persona's fields, as in a [persona] table (file keys of PERSONA_FIELDS).",
    **_TABLE_FIELDS,
)


#: Fields personas used to have (for the error's hint only): the proportional joystick gain is
#: now the crossover model's frequency.
PersonaTable.renamed = {"gain": "crossover_rad_s"}


class InlinePersonaTable(PersonaTable):  # type: ignore[misc, valid-type]
    """A ``[persona]`` table in a user file: a persona's fields, optionally over a ``base``."""

    base: tomlfile.Name | None = None


#: ``personas.toml``: persona name -> its table.
PersonasFile = dict[str, PersonaTable]  # type: ignore[valid-type]


def persona_from(table: Any, name: str, base: Persona | None = None) -> Persona:
    """The persona a validated table describes: ``base`` (default: all defaults) with the
    table's fields; its name is the table's ``name`` or else ``name``."""
    values: dict[str, Any] = {"name": table.name or name}
    if table.description is not None:
        values["description"] = table.description
    for key, attr, _, _ in PERSONA_FIELDS:
        value = getattr(table, key)
        if value is not None:
            values[attr] = value
    return replace(base or Persona(name=name), **values)


__all__ = [
    "PERSONA_FIELDS",
    "InlinePersonaTable",
    "Persona",
    "PersonaTable",
    "PersonasFile",
    "persona_from",
]
