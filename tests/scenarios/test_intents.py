"""Intents over time, and intent files: kinds, fields and their errors."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.errors import ConfigFileError
from acord_bench.scenarios.intents import (
    PATH,
    TIME,
    CompensatingIntent,
    DotsIntent,
    Intent,
    SteadyIntent,
    StepsIntent,
    SweepIntent,
    WideNarrowIntent,
    interp,
    preset_share,
)
from acord_bench.scenarios.styles import load_styles
from acord_bench.scenarios.users import builtin_intents, load_intent

STYLES = load_styles()


def test_builtin_intents_along_the_path():
    assert {
        "steady",
        "steps",
        "wide-narrow",
        "dots",
        "between",
        "sweep",
        "late-change",
        "return",
    } <= set(builtin_intents())
    for name in builtin_intents():
        assert load_intent(name).basis == PATH, name  # every built-in is tied to the path
    wn = load_intent("wide-narrow")
    assert isinstance(wn, WideNarrowIntent)
    np.testing.assert_allclose(wn.at(0.0, 0.0), STYLES.get("light-upright").as_array())
    np.testing.assert_allclose(wn.at(0.0, wn.period / 2), STYLES.get("heavy-upright").as_array())
    dots = load_intent("dots")
    assert isinstance(dots, DotsIntent)
    assert dots.at(0.0, 0.02)[0] == pytest.approx(STYLES.get("medium-upright").press)
    assert dots.at(0.0, 0.75 * dots.period)[0] == pytest.approx(-0.003)  # lifted off the paper
    assert dots.at(0.0, dots.period + 0.02)[0] > 0  # and pressed again
    between = load_intent("between")
    np.testing.assert_allclose(between.at(3.0, 0.4), [0.0035, math.radians(15.0)])
    steps = load_intent("steps")
    assert steps.change_points() == (0.25, 0.5, 0.75)
    np.testing.assert_allclose(steps.at(0.0, 0.25), STYLES.get("heavy-upright").as_array())
    np.testing.assert_allclose(steps.at(99.0, 0.249), STYLES.get("medium-upright").as_array())
    sweep = load_intent("sweep")
    assert isinstance(sweep, SweepIntent)
    np.testing.assert_allclose(sweep.at(0.0, 0.3), [0.005, math.radians(15.0)])
    ret = load_intent("return")
    np.testing.assert_allclose(ret.at(0.0, 0.1), ret.at(0.0, 0.9))  # back where it began
    assert not np.allclose(ret.at(0.0, 0.1), ret.at(0.0, 0.5))


def test_a_path_based_request_depends_on_progress_only():
    for name in ("steps", "sweep", "return", "dots", "wide-narrow"):
        intent = load_intent(name)
        for p in np.linspace(0.0, 1.0, 23):
            np.testing.assert_array_equal(intent.at(0.0, p), intent.at(37.5, p))


def test_time_based_intents_still_read_seconds(tmp_path: Path):
    f = tmp_path / "timed.toml"
    f.write_text(
        '[intent]\nkind = "steps"\nsteps = [\n{ at_s = 0, style = "light-upright" },'
        " { at_s = 3, press_mm = 4.5, pitch_deg = 12 }]\n",
        encoding="utf-8",
    )
    timed = load_intent(f)
    assert isinstance(timed, StepsIntent) and timed.basis == TIME
    assert timed.points == (0.0, 3.0) and timed.presets == ("light-upright", None)
    np.testing.assert_allclose(timed.at(3.0, 0.0), [0.0045, math.radians(12.0)])
    np.testing.assert_allclose(timed.at(2.9, 0.99), STYLES.get("light-upright").as_array())
    f.write_text(
        '[intent]\nkind = "dots"\nstyle = "heavy-tilted"\nperiod_s = 2\n', encoding="utf-8"
    )
    dots = load_intent(f)
    assert isinstance(dots, DotsIntent) and dots.basis == TIME and dots.period == 2.0


def test_defaults_mostly_want_styles_that_are_not_presets():
    from acord_bench.scenarios.user_spec import UserSpec
    from acord_bench.scenarios.users import builtin_users, load_user

    users = [load_user(n) for n in builtin_users()]
    assert all(isinstance(u, UserSpec) for u in users)
    users = [u for u in users if isinstance(u, UserSpec)]
    non_preset = [u.name for u in users if preset_share(u.intent, STYLES) < 0.5]
    assert len(non_preset) >= len(users) / 2, non_preset
    # and the simulated pilots of Reddy et al. are among them
    assert any(u.persona.p_repeat == 0.8 for u in users if u.name in non_preset)
    assert any(u.persona.p_noise == 0.15 for u in users if u.name in non_preset)


def test_intent_files_read_every_kind_and_default(tmp_path: Path):
    f = tmp_path / "pulse.toml"
    f.write_text(
        '[intent]\nkind = "dots"\nstyle = "heavy-tilted"\nperiod = 0.25\n', encoding="utf-8"
    )
    dots = load_intent(f)
    assert isinstance(dots, DotsIntent) and dots.name == "pulse" and dots.description == ""
    assert (dots.period, dots.lift_fraction, dots.lift, dots.basis) == (0.25, 0.5, 0.003, PATH)
    assert isinstance(dots.period, float)
    f.write_text(
        '[intent]\nkind = "steps"\nname = "two"\nsteps = [\n'
        '{ at = 0, style = "light-upright" }, { at = 0.5, style = "heavy-upright" }]\n',
        encoding="utf-8",
    )
    steps = load_intent(f)
    assert isinstance(steps, StepsIntent) and steps.name == "two"
    assert steps.points == (0.0, 0.5) and steps.presets == ("light-upright", "heavy-upright")


def test_a_compensating_intent_wants_its_base_style_and_carries_its_rule(tmp_path: Path):
    builtin = load_intent("compensating")
    assert isinstance(builtin, CompensatingIntent) and builtin.preset == "medium-upright"
    np.testing.assert_allclose(builtin.at(3.0, 0.4), STYLES.get("medium-upright").as_array())
    assert builtin.extra_pitch == pytest.approx(math.radians(30.0))
    f = tmp_path / "cover.toml"
    f.write_text(
        '[intent]\nkind = "compensating"\npress_mm = 3.5\npitch_deg = 10\n'
        "extra_press_mm = 2\nextra_pitch_deg = 5\nwiden_mm_per_s = 3\n"
        "tilt_deg_per_s = 8\nreturn_s = 2\nuncovered_share = 0.4\n",
        encoding="utf-8",
    )
    c = load_intent(f)
    assert isinstance(c, CompensatingIntent) and c.preset is None and c.basis == PATH
    np.testing.assert_allclose(c.at(0.0, 0.9), [0.0035, math.radians(10.0)])
    assert (c.extra_press, c.widen_rate, c.return_s, c.uncovered_share) == pytest.approx(
        (0.002, 0.003, 2.0, 0.4)
    )
    assert (c.extra_pitch, c.tilt_rate) == pytest.approx((math.radians(5), math.radians(8)))
    f.write_text('[intent]\nkind = "compensating"\nstyle = "light-tilted"\n', encoding="utf-8")
    d = load_intent(f)  # every rule field has a default
    assert isinstance(d, CompensatingIntent)
    assert (d.extra_press, d.extra_pitch, d.return_s) == pytest.approx((0.003, 0.0, 1.5))


@pytest.mark.parametrize(
    ("body", "field", "words"),
    [
        ('kind = "steady"\n', "intent.style", "missing"),
        ('style = "light-upright"\n', "intent.kind", "missing"),
        ('kind = "wiggle"\n', "intent.kind", "unknown intent kind"),
        ('kind = "steady"\nstyle = 3\n', "intent.style", "must be a string"),
        (
            'kind = "between"\nheight_mm = 3.5\npitch_deg = 15\n',
            "intent.height_mm",
            "did you mean 'press_mm'",
        ),
        ('kind = "between"\npress_mm = "3.5"\npitch_deg = 15\n', "intent.press_mm", "number"),
        ('kind = "between"\npress_mm = 3.5\npitch_deg = 50\n', "intent.pitch_deg", "between"),
        ('kind = "between"\npress_mm = true\npitch_deg = 15\n', "intent.press_mm", "number"),
        ('kind = "dots"\nstyle = "light-upright"\nperiod_s = 0\n', "intent.period_s", "between"),
        ('kind = "dots"\nstyle = "light-upright"\nperiod_s = inf\n', "intent.period_s", "finite"),
        (
            'kind = "dots"\nstyle = "light-upright"\nperiod_s = 2\nlift_fraction = 1\n',
            "intent.lift_fraction",
            "between",
        ),
        # a lift past the press axis's span weighed more than the axis (intent error 2.4)
        (
            'kind = "dots"\nstyle = "light-upright"\nperiod = 0.2\nlift_mm = 20\n',
            "intent.lift_mm",
            "between 0.1 and 10",
        ),
        (
            'kind = "wide-narrow"\nnarrow = "light-upright"\nwide = "heavy-upright"\n'
            'period_s = 2\nwaveform = "saw"\n',
            "intent.waveform",
            "sine",
        ),
        ('kind = "steps"\nsteps = []\n', "intent.steps", "must be a list like"),
        (
            'kind = "steps"\nsteps = [{ at_s = 0, style = "light-upright" }, '
            '{ at_s = 0, style = "heavy-upright" }]\n',
            "intent.steps[1].at_s",
            "increase",
        ),
        ('kind = "steps"\nsteps = [{ at_s = 0 }]\n', "intent.steps[0].style", "missing"),
        (
            'kind = "steps"\nsteps = [{ style = "light-upright" }]\n',
            "intent.steps[0].at",
            "neither",
        ),
        (
            'kind = "steps"\nsteps = [{ at = 0, at_s = 0, style = "light-upright" }]\n',
            "intent.steps[0].at",
            "both",
        ),
        (
            'kind = "steps"\nsteps = [{ at = 0, style = "light-upright" }, '
            '{ at_s = 4, style = "heavy-upright" }]\n',
            "intent.steps[1].at_s",
            "not both",
        ),
        (
            'kind = "steps"\nsteps = [{ at = 0, style = "light-upright" }, '
            '{ at = 1.5, style = "heavy-upright" }]\n',
            "intent.steps[1].at",
            "between",
        ),
        (
            'kind = "steps"\nsteps = [{ at = 0, press_mm = 3 }]\n',
            "intent.steps[0].pitch_deg",
            "missing",
        ),
        (
            'kind = "steps"\nsteps = [{ at = 0, press_mm = 30, pitch_deg = 3 }]\n',
            "intent.steps[0].press_mm",
            "between",
        ),
        (
            'kind = "steps"\nsteps = [{ at = 0, style = "light-upright", pitch_deg = 3 }]\n',
            "intent.steps[0].style",
            "not both",
        ),
        (
            'kind = "sweep"\nkeys = [{ at = 0.2, press_mm = 3, pitch_deg = 3 }]\n',
            "intent.keys[0].at",
            "start",
        ),
        ('kind = "sweep"\nkeys = []\n', "intent.keys", "must be a list like"),
        ('kind = "dots"\nstyle = "light-upright"\n', "intent.period", "missing"),
        (
            'kind = "dots"\nstyle = "light-upright"\nperiod = 0.2\nperiod_s = 2\n',
            "intent.period_s",
            "not both",
        ),
        ('kind = "dots"\nstyle = "light-upright"\nperiod = 2\n', "intent.period", "between"),
        ('kind = "compensating"\n', "intent.style", "give the base style"),
        ('kind = "compensating"\npress_mm = 3\n', "intent.pitch_deg", "missing"),
        (
            'kind = "compensating"\nstyle = "light-upright"\npress_mm = 3\n',
            "intent.style",
            "not both",
        ),
        (
            'kind = "compensating"\nstyle = "light-upright"\nextra_press_mm = 12\n',
            "intent.extra_press_mm",
            "between",
        ),
        (
            'kind = "compensating"\nstyle = "light-upright"\nextra_pitch_deg = -5\n',
            "intent.extra_pitch_deg",
            "between",
        ),
        (
            'kind = "compensating"\nstyle = "light-upright"\nreturn_s = 0\n',
            "intent.return_s",
            "between",
        ),
        (
            'kind = "compensating"\nstyle = "light-upright"\nuncovered_share = 1\n',
            "intent.uncovered_share",
            "between",
        ),
        (
            'kind = "compensating"\nstyle = "light-upright"\nperiod = 0.2\n',
            "intent.period",
            "unknown field",
        ),
    ],
)
def test_malformed_intent_files_name_the_file_and_field(
    tmp_path: Path, body: str, field: str, words: str
):
    f = tmp_path / "bad.toml"
    f.write_text("[intent]\n" + body, encoding="utf-8")
    with pytest.raises(ConfigFileError) as info:
        load_intent(f)
    assert (info.value.path, info.value.field) == (str(f), field)
    assert words in str(info.value)


def test_an_intent_file_holds_only_the_intent_table(tmp_path: Path):
    f = tmp_path / "bad.toml"
    f.write_text('[intent]\nkind = "steady"\nstyle = "light-upright"\n[user]\n', encoding="utf-8")
    with pytest.raises(ConfigFileError, match="unknown table") as info:
        load_intent(f)
    assert info.value.field == "user"


# ---- the two-float request, against the numpy code it stands in for -------------------------

_X = st.floats(allow_nan=True, allow_infinity=True, width=64) | st.sampled_from(
    [0.0, -0.0, 0.25, 0.5, 1.0, 1.0 + 1e-12]
)


@settings(max_examples=400, deadline=None)
@given(
    st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=8, unique=True).map(sorted), st.data(), _X
)
def test_the_scalar_interp_is_np_interp_to_the_bit(
    xp: list[float], data: st.DataObject, x: float
) -> None:
    fp = data.draw(
        st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=len(xp), max_size=len(xp))
    )
    # points a key may hold (and between them)
    for q in (x, *xp, *(0.5 * (a + b) for a, b in zip(xp, xp[1:], strict=False))):
        with np.errstate(invalid="ignore", over="ignore"):
            want = float(np.interp(q, xp, fp))
        assert struct.pack("<d", interp(q, xp, fp)) == struct.pack("<d", want), (q, xp, fp)


def _every_kind() -> list[Intent]:
    return [load_intent(name, STYLES) for name in builtin_intents()] + [
        SweepIntent(
            "s", "", points=(0.0, 0.3, 0.7), styles=((0.001, 0.0), (0.009, 0.6), (0.004, 0.2))
        ),
        WideNarrowIntent(
            "w", "", narrow_press=0.002, wide_press=0.008, period=0.3, waveform="square"
        ),
        DotsIntent("d", "", press=0.004, period=0.2, lift_fraction=0.3),
    ]


@settings(max_examples=200, deadline=None)
@given(st.floats(-0.5, 40.0), st.floats(-0.2, 1.2))
def test_the_two_float_request_is_the_arrays_to_the_bit(t: float, progress: float) -> None:
    for intent in _every_kind():
        want = intent.at(t, progress)
        got = intent.pair_at(t, progress)
        assert want.dtype == np.float64 and want.shape == (2,)
        assert struct.pack("<2d", *got) == want.tobytes(), intent.name
        x = progress if intent.basis == PATH else t
        assert struct.pack("<2d", *intent.pair(x)) == intent.value(x).tobytes()


@pytest.mark.parametrize(
    ("make", "says"),
    [
        (lambda: SteadyIntent("x", "", press=float("nan")), "press must be finite"),
        (lambda: StepsIntent("x", "", points=(0.0, 0.5, 0.9), styles=((0.0, 0.0),)), "as many"),
        (lambda: StepsIntent("x", "", points=(), styles=()), "at least one"),
        (lambda: StepsIntent("x", "", points=(0.5, 0.0), styles=((0.0, 0.0),) * 2), "increase"),
        (lambda: SweepIntent("x", "", points=(0.0, 1.0), styles=((0.0, 0.0),)), "as many"),
        (lambda: WideNarrowIntent("x", "", period=0.0), "period must be positive"),
        (lambda: WideNarrowIntent("x", "", waveform="triangle"), "waveform"),
        (lambda: SteadyIntent("x", "", basis="weird"), "basis"),
    ],
)
def test_an_intent_made_in_code_is_checked_as_its_file_is(make, says: str) -> None:  # noqa: ANN001
    """A NaN press ran with an intent error of NaN; a period of 0 divided by zero; styles
    without their points were an IndexError mid-episode; an unknown waveform was a sine."""
    with pytest.raises(ValueError, match=says):
        make()
