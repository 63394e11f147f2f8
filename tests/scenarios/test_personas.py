"""Personas: their ranges, and the built-in personas file."""

from __future__ import annotations

import pytest

from acord_bench.scenarios.personas import PERSONA_FIELDS, Persona
from acord_bench.scenarios.users import builtin_personas, load_persona


def test_persona_rejects_impossible_values():
    with pytest.raises(ValueError, match="p_noise"):
        Persona(p_noise=2.0)
    with pytest.raises(ValueError, match="gain"):
        Persona(gain=0.0)


def test_builtin_personas_have_every_field_in_range():
    assert {"careful", "noisy-pilot", "laggy-pilot"} <= set(builtin_personas())
    careful = load_persona("careful")
    assert careful.name == "careful" and careful.description
    assert (careful.perception_delay, careful.slider_speed) == (0.15, 0.8)
    for name in builtin_personas():
        p = load_persona(name)
        for _, attr, lo, hi in PERSONA_FIELDS:
            value = getattr(p, attr)
            assert isinstance(value, float) and lo <= value <= hi
