"""Intents over time, and intent files: kinds, fields and their errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from acord_bench.errors import ConfigFileError
from acord_bench.scenarios.intents import DotsIntent, StepsIntent, WideNarrowIntent
from acord_bench.scenarios.styles import load_styles
from acord_bench.scenarios.users import builtin_intents, load_intent

STYLES = load_styles()


def test_builtin_intents_over_time():
    assert {"steady", "steps", "wide-narrow", "dots", "between"} <= set(builtin_intents())
    wn = load_intent("wide-narrow")
    assert isinstance(wn, WideNarrowIntent)
    np.testing.assert_allclose(wn.at(0.0), STYLES.get("light-upright").as_array())
    np.testing.assert_allclose(wn.at(wn.period / 2), STYLES.get("heavy-upright").as_array())
    dots = load_intent("dots")
    assert isinstance(dots, DotsIntent)
    assert dots.at(0.1)[0] == pytest.approx(STYLES.get("medium-upright").press)
    assert dots.at(0.75 * dots.period)[0] == pytest.approx(-0.003)  # lifted off the paper
    assert dots.at(dots.period + 0.1)[0] > 0  # and pressed again
    between = load_intent("between")
    np.testing.assert_allclose(between.at(3.0), [0.0035, math.radians(15.0)])
    steps = load_intent("steps")
    assert steps.change_times() == (4.0, 8.0, 12.0, 16.0)
    np.testing.assert_allclose(steps.at(4.0), STYLES.get("heavy-upright").as_array())
    np.testing.assert_allclose(steps.at(3.99), STYLES.get("medium-upright").as_array())


def test_intent_files_read_every_kind_and_default(tmp_path: Path):
    f = tmp_path / "pulse.toml"
    f.write_text('[intent]\nkind = "dots"\nstyle = "heavy-tilted"\nperiod_s = 2\n')
    dots = load_intent(f)
    assert isinstance(dots, DotsIntent) and dots.name == "pulse" and dots.description == ""
    assert (dots.period, dots.lift_fraction, dots.lift) == (2.0, 0.5, 0.003)
    assert isinstance(dots.period, float)
    f.write_text('[intent]\nkind = "steps"\nname = "two"\nsteps = [\n'
                 '{ at_s = 0, style = "light-upright" }, { at_s = 3, style = "heavy-upright" }]\n')
    steps = load_intent(f)
    assert isinstance(steps, StepsIntent) and steps.name == "two"
    assert steps.times == (0.0, 3.0) and steps.presets == ("light-upright", "heavy-upright")


@pytest.mark.parametrize(
    ("body", "field", "words"),
    [
        ('kind = "steady"\n', "intent.style", "missing"),
        ('style = "light-upright"\n', "intent.kind", "missing"),
        ('kind = "wiggle"\n', "intent.kind", "unknown intent kind"),
        ('kind = "steady"\nstyle = 3\n', "intent.style", "must be a string"),
        ('kind = "between"\nheight_mm = 3.5\npitch_deg = 15\n', "intent.height_mm",
         "did you mean 'press_mm'"),
        ('kind = "between"\npress_mm = "3.5"\npitch_deg = 15\n', "intent.press_mm", "number"),
        ('kind = "between"\npress_mm = 3.5\npitch_deg = 50\n', "intent.pitch_deg", "between"),
        ('kind = "between"\npress_mm = true\npitch_deg = 15\n', "intent.press_mm", "number"),
        ('kind = "dots"\nstyle = "light-upright"\nperiod_s = 0\n', "intent.period_s", "between"),
        ('kind = "dots"\nstyle = "light-upright"\nperiod_s = inf\n', "intent.period_s",
         "finite"),
        ('kind = "dots"\nstyle = "light-upright"\nperiod_s = 2\nlift_fraction = 1\n',
         "intent.lift_fraction", "between"),
        ('kind = "wide-narrow"\nnarrow = "light-upright"\nwide = "heavy-upright"\n'
         'period_s = 2\nwaveform = "saw"\n', "intent.waveform", "sine"),
        ('kind = "steps"\nsteps = []\n', "intent.steps", "must be a list like"),
        ('kind = "steps"\nsteps = [{ at_s = 0, style = "light-upright" }, '
         '{ at_s = 0, style = "heavy-upright" }]\n', "intent.steps[1].at_s", "increase"),
        ('kind = "steps"\nsteps = [{ at_s = 0 }]\n', "intent.steps[0].style", "missing"),
    ],
)
def test_malformed_intent_files_name_the_file_and_field(
    tmp_path: Path, body: str, field: str, words: str
):
    f = tmp_path / "bad.toml"
    f.write_text("[intent]\n" + body)
    with pytest.raises(ConfigFileError) as info:
        load_intent(f)
    assert (info.value.path, info.value.field) == (str(f), field)
    assert words in str(info.value)


def test_an_intent_file_holds_only_the_intent_table(tmp_path: Path):
    f = tmp_path / "bad.toml"
    f.write_text('[intent]\nkind = "steady"\nstyle = "light-upright"\n[user]\n')
    with pytest.raises(ConfigFileError, match="unknown table") as info:
        load_intent(f)
    assert info.value.field == "user"
