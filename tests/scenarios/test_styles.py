"""The shared style definition: the built-in file and the errors of a malformed one."""

from __future__ import annotations

import math

import pytest

from acord_bench import tomlfile
from acord_bench.errors import ConfigFileError, UnknownNameError
from acord_bench.scenarios.styles import StylesFile, load_styles


def test_builtin_styles():
    styles = load_styles()
    assert len(styles.presets) == 6 and styles.press_range == (0.0, 0.01)
    assert styles.pitch_range == (0.0, math.radians(40.0))
    heavy = styles.get("heavy-tilted")
    assert (heavy.press, heavy.pitch) == (0.008, math.radians(30.0))
    assert heavy.press_mm == 8.0 and heavy.pitch_deg == pytest.approx(30.0)
    with pytest.raises(UnknownNameError, match="heavy-tilted"):
        styles.get("heavy-tiltd")


AXES = "[axes]\npress_mm = [0.0, 10.0]\npitch_deg = [0.0, 40.0]\n"


@pytest.mark.parametrize(
    ("text", "field", "words"),
    [
        (
            AXES.replace("press_mm", "height_mm") + '[[style]]\nname = "a"\npress_mm = 1\n'
            "pitch_deg = 0\n",
            "axes.height_mm",
            "did you mean 'press_mm'",
        ),
        (
            AXES + '[[style]]\nname = "a"\nheight_mm = 1\npitch_deg = 0\n',
            "style[0].height_mm",
            "did you mean 'press_mm'",
        ),
        (AXES + '[[style]]\nname = "a"\npitch_deg = 0\n', "style[0].press_mm", "missing"),
        (
            AXES.replace("[0.0, 10.0]", "[10.0, 0.0]") + '[[style]]\nname = "a"\npress_mm = 1\n'
            "pitch_deg = 0\n",
            "axes.press_mm",
            "low < high",
        ),
        ("style = []\n" + AXES, "style", "at least one"),
        (
            AXES + '[[style]]\nname = "a"\npress_mm = 1\npitch_deg = 0\n'
            '[[style]]\nname = "a"\npress_mm = 2\npitch_deg = 0\n',
            "style[1].name",
            "second",
        ),
    ],
)
def test_malformed_styles_file_names_the_field(text: str, field: str, words: str):
    with pytest.raises(ConfigFileError) as info:
        tomlfile.read_text(StylesFile, text, "styles.toml")
    assert (info.value.path, info.value.field) == ("styles.toml", field)
    assert words in str(info.value)
