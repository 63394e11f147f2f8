"""The simulated user against fake plants (no robot): closed loops, persona effects, menus."""

from __future__ import annotations

import dataclasses
import enum

import numpy as np
import pytest

from acord_bench.errors import UnknownNameError
from acord_bench.scenarios.intents import SteadyIntent, StepsIntent
from acord_bench.scenarios.personas import Persona
from acord_bench.scenarios.simulated_user import SimulatedUser
from acord_bench.scenarios.styles import StyleSpace, load_styles
from acord_bench.scenarios.users import load_intent, load_persona, load_user, make_user

DT = 0.05
STYLES = load_styles()


def ideal(persona: Persona) -> Persona:
    """The same person without any noise, lapse or corruption."""
    return dataclasses.replace(
        persona, perception_noise=0.0, motor_noise=0.0, lapse_rate=0.0, p_repeat=0.0, p_noise=0.0
    )


def user(persona: str | Persona, intent: str, styles: StyleSpace = STYLES) -> SimulatedUser:
    p = load_persona(persona) if isinstance(persona, str) else persona
    return SimulatedUser(p, load_intent(intent), styles)


class JoystickPlant:
    """Integrates the stick into the style: achieved += rate * input * dt (normalised units)."""

    def __init__(self, start: np.ndarray, rate: float = 1.0) -> None:
        self.style, self.rate = np.asarray(start, dtype=float).copy(), rate

    def step(self, u: np.ndarray) -> None:
        self.style = self.style + self.rate * u * DT


class SliderPlant:
    """Sliders set a style through a map the user does not know, reached with a first-order lag."""

    def __init__(
        self,
        start: np.ndarray,
        slope: tuple[float, float],
        offset: tuple[float, float] = (0.5, 0.5),
        tau: float = 0.2,
    ) -> None:
        self.style = np.asarray(start, dtype=float).copy()
        self.slope, self.offset, self.tau = np.array(slope), np.array(offset), tau

    def step(self, k: np.ndarray) -> None:
        goal = self.offset + self.slope * (k - 0.5)
        self.style = self.style + (goal - self.style) * DT / self.tau


def run(
    u: SimulatedUser,
    plant: JoystickPlant | SliderPlant,
    kind: str,
    seconds: float,
    seed: int = 0,
    reset: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, achieved minus intended (normalised), and inputs, per step."""
    if reset:
        u.reset(seed, kind, DT)
    ts, errs, inputs = [], [], []
    for i in range(round(seconds / DT)):
        t = i * DT
        inp = u.act_on(t, STYLES.denormalise(plant.style))
        assert inp is not None
        errs.append(plant.style - u.intended_normalised(t))
        inputs.append(inp)
        ts.append(t)
        plant.step(inp)
    return np.array(ts), np.array(errs), np.array(inputs)


# ---- closed loops ----------------------------------------------------------------------------


@pytest.mark.parametrize("start", [(0.1, 0.0), (0.9, 0.9)])
def test_joystick_drives_style_to_intent(start: tuple[float, float]):
    u = user(ideal(load_persona("careful")), "between")
    ts, err, inp = run(u, JoystickPlant(np.array(start)), "joystick", 6.0)
    assert np.abs(inp).max() <= 1.0
    assert np.abs(err[ts >= 3.0]).max() < 0.04  # within the dead zone's tolerance of gain
    assert np.abs(err[0]).max() > 0.3


@pytest.mark.parametrize("slope", [(0.8, 0.9), (-0.8, -0.9), (1.2, -0.7)])
def test_sliders_drive_style_to_intent_without_knowing_the_map(slope: tuple[float, float]):
    u = user(ideal(load_persona("careful")), "between")
    ts, err, k = run(u, SliderPlant(np.array([0.5, 0.5]), slope), "sliders", 10.0)
    assert ((k >= 0.0) & (k <= 1.0)).all()
    np.testing.assert_allclose(k[0], 0.5, atol=0.05)  # starts from the neutral guess
    assert np.abs(err[ts >= 5.0]).max() < 0.05
    # the user has found each slider's direction
    assert (np.sign(u.slider_slopes()) == np.sign(slope)).all()


def test_sliders_recover_from_a_misleading_start():
    # The brush is still settling (pitch rising on its own) while the user first tries the
    # sliders, which makes a decreasing pitch slider look increasing; pushing it to its end
    # then only makes things worse, and the user tries the other way.
    u = user(ideal(load_persona("careful")), "between")
    plant = SliderPlant(np.array([0.5, 0.0]), (-0.8, -0.8), tau=0.6)
    ts, err, _ = run(u, plant, "sliders", 12.0)
    assert np.abs(err[ts >= 8.0]).max() < 0.05
    assert (u.slider_slopes() < 0).all()


def test_sliders_follow_steps_with_a_decreasing_map():
    u = user(ideal(load_persona("careful")), "steps")
    ts, err, _ = run(u, SliderPlant(np.array([0.5, 0.0]), (-0.9, -0.9)), "sliders", 16.0)
    for change in (4.0, 8.0, 12.0):  # settled again before the next change
        settled = (ts > change + 3.0) & (ts < change + 4.0)
        assert np.abs(err[settled]).max() < 0.06, change


def test_step_is_followed_after_the_reaction_time():
    persona = ideal(load_persona("careful"))
    u = user(persona, "steps")
    intent = u.intent
    assert isinstance(intent, StepsIntent)
    plant = JoystickPlant(STYLES.normalise(intent.at(0.0)))
    ts, err, inp = run(u, plant, "joystick", 7.5)
    before = ts < 4.0
    assert np.abs(inp[before]).max() == 0.0  # on the intent: hands off
    moving = ts[(ts >= 4.0) & (np.abs(inp).max(axis=1) > 0.0)]
    assert moving[0] == pytest.approx(4.0 + persona.reaction_time, abs=DT + 1e-9)
    assert np.abs(err[ts >= 7.0]).max() < 0.04  # followed within about 3 s


def test_dead_zone_leaves_small_errors_alone():
    persona = dataclasses.replace(ideal(load_persona("careful")), dead_zone=0.2)
    u = user(persona, "steady")
    target = STYLES.normalise(u.intended(0.0))
    _, _, inp = run(u, JoystickPlant(target + np.array([0.08, -0.08])), "joystick", 1.0)
    assert np.abs(inp).max() == 0.0  # gain 2 x 0.08 = 0.16 < dead zone


# ---- persona effects -------------------------------------------------------------------------


def test_laggy_pilot_repeats_its_last_action():
    u = user("laggy-pilot", "wide-narrow")
    u.reset(0, "joystick", DT)
    flags = []
    repeated_exactly = []
    plant = JoystickPlant(np.array([0.2, 0.0]))
    prev = None
    for i in range(600):
        t = i * DT
        a = u.act_on(t, STYLES.denormalise(plant.style))
        assert a is not None
        flags.append(u.last_corruption == "repeat")
        if u.last_corruption == "repeat":
            repeated_exactly.append(prev is not None and np.array_equal(a, prev))
        prev = a
        plant.step(a)
    assert np.mean(flags) == pytest.approx(0.8, abs=0.1)
    assert all(repeated_exactly)


def test_noisy_pilot_replaces_some_actions_at_random():
    u = user("noisy-pilot", "steps")
    u.reset(3, "joystick", DT)
    plant = JoystickPlant(np.array([0.5, 0.0]))
    noisy, attending, random_values = 0, 0, []
    for i in range(1200):
        a = u.act_on((i % 400) * DT, STYLES.denormalise(plant.style))
        assert a is not None
        if u.last_corruption != "lapse":
            attending += 1
        if u.last_corruption == "noise":
            noisy += 1
            random_values.append(a)
        plant.step(a)
        plant.style = np.clip(plant.style, -0.5, 1.5)
    assert noisy / attending == pytest.approx(0.15, abs=0.04)
    vals = np.array(random_values)
    assert vals.min() >= -1.0 and vals.max() <= 1.0
    assert np.abs(vals).mean() == pytest.approx(0.5, abs=0.1)  # uniform on [-1, 1]


def test_lapses_release_the_joystick_and_leave_sliders_alone():
    persona = dataclasses.replace(load_persona("careful"), lapse_rate=1.0, lapse_duration=0.5)
    u = user(persona, "wide-narrow")
    u.reset(1, "joystick", DT)
    plant = JoystickPlant(np.array([0.0, 0.5]))
    lapsed = []
    for i in range(200):
        a = u.act_on(i * DT, STYLES.denormalise(plant.style))
        assert a is not None
        if u.last_corruption == "lapse":
            lapsed.append(a)
        plant.step(a)
    # a lapse a second, half a second each: about a third of the time
    assert 0.15 < len(lapsed) / 200 < 0.55
    assert np.abs(np.array(lapsed)).max() == 0.0

    u.reset(1, "sliders", DT)
    splant = SliderPlant(np.array([0.0, 0.5]), (1.0, 1.0))
    prev = np.full(2, 0.5)
    for i in range(200):
        k = u.act(i * DT, STYLES.denormalise(splant.style))
        assert k is not None
        if u.last_corruption == "lapse":
            np.testing.assert_array_equal(k, prev)
            assert u.last_effort == 0.0
        prev = k
        splant.step(k)


def test_perception_delay_shows_in_what_the_user_sees():
    persona = dataclasses.replace(ideal(load_persona("careful")), perception_delay=0.5)
    u = user(persona, "steady")
    u.reset(0, "joystick", DT)
    for i in range(30):
        t = i * DT
        u.act(t, np.array([0.001 * i, 0.0]))
        seen = u.diagnostics()["user_perceived"]
        assert isinstance(seen, list)
        j = max(0, i - 10)  # 0.5 s at 0.05 s a step
        assert seen[0] == pytest.approx(STYLES.normalise(np.array([0.001 * j, 0.0]))[0])


def test_effort_accounting():
    u = user("careful", "between")
    _, _, inp = run(u, JoystickPlant(np.array([0.1, 0.1])), "joystick", 3.0)
    assert u.effort == pytest.approx(np.abs(inp).sum() * DT)
    assert u.last_effort == pytest.approx(np.abs(inp[-1]).sum() * DT)

    _, _, k = run(u, SliderPlant(np.array([0.5, 0.5]), (1.0, 1.0)), "sliders", 3.0)
    moves = np.abs(np.diff(np.vstack([[0.5, 0.5], k]), axis=0)).sum()
    assert u.effort == pytest.approx(moves)

    u.reset(0, "none", DT)
    assert u.act(0.0, np.zeros(2)) is None and u.effort == 0.0


def test_same_seed_same_inputs_different_seed_different_inputs():
    for kind, plant_of in (
        ("joystick", lambda: JoystickPlant(np.array([0.3, 0.3]))),
        ("sliders", lambda: SliderPlant(np.array([0.3, 0.3]), (-1.0, 1.0))),
    ):
        u = make_user(load_user("noisy-steps"))
        a = run(u, plant_of(), kind, 5.0, seed=11)[2]
        b = run(u, plant_of(), kind, 5.0, seed=11)[2]
        c = run(u, plant_of(), kind, 5.0, seed=12)[2]
        np.testing.assert_array_equal(a, b)
        assert not np.array_equal(a, c)


def test_menu_picks_the_intended_preset():
    for preset in STYLES.presets:
        intent = SteadyIntent(preset.name, "", press=preset.press, pitch=preset.pitch)
        u = SimulatedUser(load_persona("careful"), intent, STYLES)
        for seed in range(5):
            u.reset(seed, "menu", DT)
            assert STYLES.presets[u.choose(list(STYLES.presets))] == preset
            assert u.act(0.0, np.zeros(2)) is None
    # a step intent is chosen by its first style
    u = make_user(load_user("steps"))
    u.reset(0, "menu", DT)
    assert STYLES.presets[u.choose(list(STYLES.presets))].name == "medium-upright"


def test_a_very_noisy_eye_sometimes_picks_a_neighbour_deterministically():
    persona = dataclasses.replace(load_persona("noisy-pilot"), perception_noise=0.25)
    u = SimulatedUser(persona, load_intent("steady"), STYLES)
    picks = []
    for seed in range(40):
        u.reset(seed, "menu", DT)
        first = u.choose(list(STYLES.presets))
        u.reset(seed, "menu", DT)
        assert u.choose(list(STYLES.presets)) == first
        picks.append(STYLES.presets[first].name)
    assert 0 < picks.count("medium-upright") < len(picks)
    assert picks.count("medium-upright") > len(picks) / 3


def test_input_kind_accepts_the_enum_value_and_rejects_unknown_kinds():
    class Kind(str, enum.Enum):  # stands in for controllers.base.InputKind
        JOYSTICK = "joystick"

    u = user("careful", "steady")
    u.reset(0, Kind.JOYSTICK, DT)
    out = u.act(0.0, np.array([0.0, 0.0]))
    assert out is not None and out.shape == (2,)
    with pytest.raises(UnknownNameError, match="joystick"):
        u.reset(0, "joystik", DT)
