"""The simulated user against fake plants (no robot): what it sees, how the McRuer
intermittent operator moves, persona effects, effort counts, menus, determinism."""

from __future__ import annotations

import dataclasses
import enum
import inspect

import numpy as np
import pytest

from acord_bench.errors import UnknownNameError
from acord_bench.scenarios.intents import SteadyIntent, StepsIntent
from acord_bench.scenarios.paint import BrushParams
from acord_bench.scenarios.perception import Seen, example_widths
from acord_bench.scenarios.personas import Persona
from acord_bench.scenarios.simulated_user import SimulatedUser
from acord_bench.scenarios.styles import StyleSpace, load_styles
from acord_bench.scenarios.users import load_intent, load_persona, load_user, make_user

DT = 0.05
STYLES = load_styles()
BRUSH = BrushParams()
#: what the presets' example strokes taught every simulated user of STYLES
BELIEF = example_widths(STYLES)
#: the joystick plant's normalised style units per second at full deflection (press, pitch),
#: as shared autonomy's alpha = 0.5 blend gives at the default action scale
RATE = np.array([1.0, 0.43])


def ideal(persona: Persona) -> Persona:
    """The same person without any noise, lapse or corruption, with an eye that sees every
    change at every step (no JND, no glance interval)."""
    return dataclasses.replace(
        persona,
        perception_noise=0.0,
        motor_noise=0.0,
        lapse_rate=0.0,
        p_repeat=0.0,
        p_noise=0.0,
        width_weber=0.0,
        tilt_jnd_deg=0.0,
        glance_interval=0.0,
    )


def user(persona: str | Persona, intent: str, styles: StyleSpace = STYLES) -> SimulatedUser:
    p = load_persona(persona) if isinstance(persona, str) else persona
    return SimulatedUser(p, load_intent(intent), styles)


def view(t: float, progress: float, style: np.ndarray) -> Seen:
    """What a person sees of a brush at normalised ``style`` (no canvas: a stand-in for the
    measured stroke): the width that person expects of that press, or the gap."""
    press, pitch = STYLES.denormalise(style)
    width = BELIEF.width(press, pitch, (1.0, 0.0)) if press > 0 else 0.0
    return Seen(t, progress, width, max(0.0, -press), pitch)


class JoystickPlant:
    """Integrates the stick into the style: achieved += rate * input * dt (normalised units)."""

    def __init__(self, start: np.ndarray, rate: np.ndarray = RATE) -> None:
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


def progress_at(t: float, speed: float = 1 / 16, settle: float = 1.0) -> float:
    """The path fraction painted at ``t``: still for ``settle`` s, then ``speed`` per second."""
    return float(np.clip((t - settle) * speed, 0.0, 1.0))


def run(
    u: SimulatedUser,
    plant: JoystickPlant | SliderPlant,
    kind: str,
    seconds: float,
    seed: int = 0,
    speed: float = 1 / 16,
) -> dict[str, np.ndarray]:
    """Per step: t, progress, achieved - intended (normalised), input, moving, correction."""
    u.reset(seed, kind, DT)
    rows: dict[str, list] = {
        k: [] for k in ("t", "progress", "err", "input", "moving", "correction", "request")
    }
    for i in range(round(seconds / DT)):
        t = i * DT
        prog = progress_at(t, speed)
        want = u.intended_normalised(t, prog)
        inp = u.act(view(t, prog, plant.style))
        assert inp is not None
        d = u.diagnostics()
        for key, value in (
            ("t", t),
            ("progress", prog),
            ("err", plant.style - want),
            ("input", inp),
            ("moving", d["user_moving"]),
            ("correction", d["user_correction"]),
            ("request", d["user_request"]),
        ):
            rows[key].append(value)
        plant.step(inp)
    return {k: np.array(v) for k, v in rows.items()}


def onsets(moving: np.ndarray) -> np.ndarray:
    """Indices where the hand starts to move after being still."""
    m = moving.astype(bool)
    return np.flatnonzero(m & ~np.concatenate([[False], m[:-1]]))


# ---- what the user sees ----------------------------------------------------------------------


def test_the_user_gets_only_what_a_person_sees():
    assert list(inspect.signature(SimulatedUser.act).parameters) == ["self", "seen"]
    u = user("careful", "steady")
    # a stroke as wide as the paint model lays it at a preset press reads back as about that
    # press (the example strokes were measured on the raster, so not exactly); pitch as seen
    for preset in ("light-upright", "medium-upright", "heavy-upright"):
        u.reset(0, "joystick", DT)
        press = STYLES.get(preset).press
        got = u.perceive(Seen(0.0, 0.0, BRUSH.width(press), 0.0, 0.3))
        assert abs(got[0] - press) < 0.0003, preset
        assert got[1] == 0.3
    # a lifted brush is seen as lifted: press = -lift
    u.reset(0, "joystick", DT)
    np.testing.assert_allclose(u.perceive(Seen(0.0, 0.0, 0.0, 0.003, 0.1)), [-0.003, 0.1])


def test_press_is_read_through_the_example_strokes_not_the_width_law():
    """Between and beyond the presets the user guesses (linear between example strokes), so
    the same stroke reads as a press that is not the width law's exact inverse; a brush whose
    example strokes were wider teaches a person to read the same stroke as lighter."""
    u = user(ideal(load_persona("careful")), "steady")
    u.reset(0, "joystick", DT)
    press = 0.0035  # between light (2 mm) and medium (5 mm)
    got = u.perceive(Seen(0.0, 0.0, BRUSH.width(press), 0.0, 0.0))[0]
    assert 0.0 < abs(got - press) < 0.0005
    wide = example_widths(STYLES, BrushParams(width_max=16e-3))
    assert wide.press(BRUSH.width(press), 0.0, (1.0, 0.0)) < u.belief.press(
        BRUSH.width(press), 0.0, (1.0, 0.0)
    )


def test_changes_below_a_jnd_are_not_perceived():
    """The held width moves only when the stroke differs from it by more than width_weber of
    it; the held tilt only by more than tilt_jnd_deg."""
    persona = dataclasses.replace(ideal(load_persona("careful")), width_weber=0.1, tilt_jnd_deg=1.2)
    u = user(persona, "steady")
    u.reset(0, "joystick", DT)
    w0 = 0.007
    first = u.perceive(Seen(0.0, 0.0, w0, 0.0, 0.2))
    # 8 % wider and 1 deg more tilt: below both JNDs, the percept holds
    held = u.perceive(Seen(DT, 0.0, w0 * 1.08, 0.0, 0.2 + np.radians(1.0)))
    np.testing.assert_array_equal(held, first)
    # 12 % wider and 1.5 deg more: both seen
    moved = u.perceive(Seen(2 * DT, 0.0, w0 * 1.12, 0.0, 0.2 + np.radians(1.5)))
    assert moved[0] > first[0] and moved[1] == pytest.approx(0.2 + np.radians(1.5))
    # a slow drift is noticed once it adds up to a JND from what is held
    u.reset(0, "joystick", DT)
    seen = [u.perceive(Seen(i * DT, 0.0, w0 * (1 + 0.011 * i), 0.0, 0.0))[0] for i in range(15)]
    changes = np.flatnonzero(np.diff(seen)) + 1
    assert changes.tolist() == [10]  # at 1.11 w0 the first time (1.099 w0 not yet)


def test_between_glances_the_percept_holds():
    persona = dataclasses.replace(ideal(load_persona("careful")), glance_interval=0.3)
    u = user(persona, "steady")
    u.reset(0, "joystick", DT)
    widths = np.linspace(0.005, 0.009, 12)
    seen = [u.perceive(Seen(i * DT, 0.0, w, 0.0, 0.0))[0] for i, w in enumerate(widths)]
    # a new look at 0, 0.3 and 0.6 s (steps 0, 6): constant in between
    assert len(set(seen[0:6])) == 1 and len(set(seen[6:12])) == 1 and seen[6] > seen[0]


def test_perception_delay_shows_in_what_the_user_sees():
    persona = dataclasses.replace(
        ideal(load_persona("careful")), perception_delay=0.5, effective_delay=0.6
    )
    u = user(persona, "steady")
    u.reset(0, "joystick", DT)
    for i in range(30):
        t = i * DT
        u.act(view(t, 0.0, np.array([0.1 + 0.01 * i, 0.0])))
        seen = u.diagnostics()["user_perceived"]
        assert isinstance(seen, list)
        j = max(0, i - 10)  # 0.5 s at 0.05 s a step
        assert seen[0] == pytest.approx(0.1 + 0.01 * j, abs=1e-6)


# ---- the intermittent McRuer operator --------------------------------------------------------


@pytest.mark.parametrize("start", [(0.1, 0.0), (0.9, 0.9)])
def test_joystick_drives_style_to_intent(start: tuple[float, float]):
    u = user(ideal(load_persona("careful")), "between")
    r = run(u, JoystickPlant(np.array(start)), "joystick", 8.0)
    assert np.abs(r["input"]).max() <= 1.0
    assert np.abs(r["err"][r["t"] >= 5.0]).max() < 0.05  # within the trigger threshold or so
    assert np.abs(r["err"][0]).max() > 0.3


def test_corrections_come_in_bursts_with_pauses_and_a_refractory_period():
    persona = ideal(load_persona("careful"))
    u = user(persona, "steps")
    intent = u.intent
    assert isinstance(intent, StepsIntent)
    r = run(u, JoystickPlant(STYLES.normalise(intent.value(0.0))), "joystick", 18.0)
    moving = r["moving"].astype(bool)
    assert 0.1 < moving.mean() < 0.6  # moves for part of the time, rests for the rest
    starts = onsets(r["moving"])
    assert len(starts) >= 4  # at least one burst per change of request
    # between bursts the hand is still for more than a step
    gaps = [np.flatnonzero(~moving[a:])[0] for a in starts if (~moving[a:]).any()]
    assert all(g >= 2 for g in gaps)
    # submovements begin at least the refractory period apart
    begun = r["t"][r["correction"] > 0]
    assert np.diff(begun).min() >= persona.refractory - 1e-9
    assert u.corrections == int(r["correction"].sum()) == len(begun)


def test_a_step_is_followed_with_some_overshoot_and_settles():
    persona = ideal(load_persona("careful"))
    u = user(persona, "steps")
    intent = u.intent
    assert isinstance(intent, StepsIntent)
    r = run(u, JoystickPlant(STYLES.normalise(intent.value(0.0))), "joystick", 18.0)
    change = 1.0 + 0.25 * 16.0  # progress 0.25 at 40 mm/s-like speed 1/16 per s after 1 s
    after = (r["t"] > change) & (r["t"] < change + 3.0)
    # press rises 0.3 (medium -> heavy): err goes from -0.3 through 0 to a positive overshoot
    assert r["err"][after, 0].max() > 0.01
    settled = (r["t"] > change + 2.5) & (r["t"] < change + 4.0)
    assert np.abs(r["err"][settled]).max() < 0.05


def test_the_request_is_acted_on_after_the_reaction_time():
    persona = ideal(load_persona("careful"))
    u = user(persona, "steps")
    intent = u.intent
    assert isinstance(intent, StepsIntent)
    r = run(u, JoystickPlant(STYLES.normalise(intent.value(0.0))), "joystick", 7.5)
    change = 1.0 + 0.25 * 16.0
    before = r["t"] < change
    assert np.abs(r["input"][before]).max() == 0.0  # on the intent: hands off
    moving = r["t"][(r["t"] >= change) & r["moving"].astype(bool)]
    assert moving[0] == pytest.approx(change + persona.reaction_time, abs=DT + 1e-9)


def test_path_based_requests_meet_the_user_at_the_same_place_whatever_the_speed():
    u = user(ideal(load_persona("careful")), "return")
    slow = run(u, JoystickPlant(np.array([0.3, 0.2])), "joystick", 30.0, speed=1 / 24)
    fast = run(u, JoystickPlant(np.array([0.3, 0.2])), "joystick", 15.0, speed=1 / 10)
    for p in (0.2, 0.5, 0.9):
        i, j = np.argmax(slow["progress"] >= p), np.argmax(fast["progress"] >= p)
        np.testing.assert_allclose(
            u.intended_normalised(slow["t"][i], slow["progress"][i]),
            u.intended_normalised(fast["t"][j], fast["progress"][j]),
        )
    # the change at 0.35 of the path is acted on when the brush passed 0.35 a reaction time ago
    for r, speed in ((slow, 1 / 24), (fast, 1 / 10)):
        jump = np.flatnonzero(np.abs(np.diff(r["request"][:, 0])) > 0.1)[0] + 1
        passed = 1.0 + 0.35 / speed
        assert r["t"][jump] == pytest.approx(passed + 0.4, abs=DT + 1e-9)


@pytest.mark.parametrize("slope", [(0.8, 0.9), (-0.8, -0.9), (1.2, -0.7)])
def test_sliders_drive_style_to_intent_without_knowing_the_map(slope: tuple[float, float]):
    u = user(ideal(load_persona("careful")), "between")
    r = run(u, SliderPlant(np.array([0.5, 0.5]), slope), "sliders", 14.0)
    k = r["input"]
    assert ((k >= 0.0) & (k <= 1.0)).all()
    np.testing.assert_allclose(k[0], 0.5, atol=0.05)  # starts from the neutral guess
    assert np.abs(r["err"][r["t"] >= 8.0]).max() < 0.06
    # the user has found each slider's direction
    assert (np.sign(u.slider_slopes()) == np.sign(slope)).all()
    # sliders too are moved in bursts, and stay put in between
    assert r["moving"].mean() < 0.9 and len(onsets(r["moving"])) >= 1


def test_sliders_recover_from_a_misleading_start():
    # The brush is still settling (pitch rising on its own) while the user first tries the
    # sliders, which makes a decreasing pitch slider look increasing; pushing it to its end
    # then only makes things worse, and the user tries the other way.
    u = user(ideal(load_persona("careful")), "between")
    plant = SliderPlant(np.array([0.5, 0.0]), (-0.8, -0.8), tau=0.6)
    r = run(u, plant, "sliders", 16.0)
    assert np.abs(r["err"][r["t"] >= 11.0]).max() < 0.06
    assert (u.slider_slopes() < 0).all()


def test_sliders_follow_path_based_steps_with_a_decreasing_map():
    u = user(ideal(load_persona("careful")), "steps")
    r = run(u, SliderPlant(np.array([0.5, 0.0]), (-0.9, -0.9)), "sliders", 17.0)
    for p in (0.25, 0.5, 0.75):  # settled again before the next change
        change = 1.0 + 16.0 * p
        settled = (r["t"] > change + 3.0) & (r["t"] < change + 4.0)
        assert np.abs(r["err"][settled]).max() < 0.07, p


# ---- persona effects -------------------------------------------------------------------------


def drive(u: SimulatedUser, kind: str, steps: int, seed: int, start=(0.2, 0.0)):
    u.reset(seed, kind, DT)
    plant = JoystickPlant(np.array(start))
    out = []
    for i in range(steps):
        t = (i % 400) * DT
        a = u.act(view(t, progress_at(t), plant.style))
        assert a is not None
        out.append((a, u.last_corruption))
        plant.step(a)
        plant.style = np.clip(plant.style, -0.3, 1.3)
    return out


def test_laggy_pilot_repeats_its_last_action():
    u = user("laggy-pilot", "sweep")
    out = drive(u, "joystick", 600, 0)
    flags = [c == "repeat" for _, c in out]
    assert np.mean(flags) == pytest.approx(0.8, abs=0.1)
    assert all(np.array_equal(out[i][0], out[i - 1][0]) for i in range(1, 600) if flags[i])


def test_noisy_pilot_replaces_some_actions_at_random():
    u = user("noisy-pilot", "steps")
    out = drive(u, "joystick", 1200, 3, start=(0.5, 0.0))
    attending = [c for _, c in out if c != "lapse"]
    noisy = np.array([a for a, c in out if c == "noise"])
    assert len(noisy) / len(attending) == pytest.approx(0.15, abs=0.04)
    assert noisy.min() >= -1.0 and noisy.max() <= 1.0
    assert np.abs(noisy).mean() == pytest.approx(0.5, abs=0.1)  # uniform on [-1, 1]


def test_lapses_release_the_joystick_and_leave_sliders_alone():
    persona = dataclasses.replace(load_persona("careful"), lapse_rate=1.0, lapse_duration=0.5)
    u = user(persona, "sweep")
    out = drive(u, "joystick", 200, 1, start=(0.0, 0.5))
    lapsed = [a for a, c in out if c == "lapse"]
    assert 0.15 < len(lapsed) / 200 < 0.55  # a lapse a second, half a second each
    assert np.abs(np.array(lapsed)).max() == 0.0

    u.reset(1, "sliders", DT)
    splant = SliderPlant(np.array([0.0, 0.5]), (1.0, 1.0))
    prev = np.full(2, 0.5)
    for i in range(200):
        t = i * DT
        k = u.act(view(t, progress_at(t), splant.style))
        assert k is not None
        if u.last_corruption == "lapse":
            np.testing.assert_array_equal(k, prev)
            assert u.last_effort == 0.0 and not u.last_moving
        prev = k
        splant.step(k)


# ---- effort ----------------------------------------------------------------------------------


def test_effort_moving_steps_and_corrections():
    u = user("careful", "return")
    r = run(u, JoystickPlant(np.array([0.1, 0.1])), "joystick", 12.0)
    inp = r["input"]
    assert u.effort == pytest.approx(np.abs(inp).sum() * DT)
    assert u.last_effort == pytest.approx(np.abs(inp[-1]).sum() * DT)
    deflected = (np.abs(inp) >= u.persona.dead_zone).any(axis=1)
    assert u.moving_steps == int(deflected.sum()) == int(r["moving"].sum())
    assert u.corrections == int(r["correction"].sum()) >= len(onsets(r["moving"])) >= 3

    r = run(u, SliderPlant(np.array([0.5, 0.5]), (1.0, 1.0)), "sliders", 12.0)
    k = r["input"]
    moves = np.abs(np.diff(np.vstack([[0.5, 0.5], k]), axis=0))
    assert u.effort == pytest.approx(moves.sum())
    assert u.moving_steps == int((moves.sum(axis=1) > 1e-12).sum())
    assert u.corrections == int(r["correction"].sum()) >= 3

    u.reset(0, "menu", DT)
    u.choose(list(STYLES.presets))
    assert u.act(view(0.0, 0.0, np.zeros(2))) is None
    assert (u.effort, u.moving_steps, u.corrections) == (0.0, 0, 1)  # a menu pick is one
    u.reset(0, "none", DT)
    assert u.act(view(0.0, 0.0, np.zeros(2))) is None and u.corrections == 0


def test_same_seed_same_inputs_different_seed_different_inputs():
    for kind, plant_of in (
        ("joystick", lambda: JoystickPlant(np.array([0.3, 0.3]))),
        ("sliders", lambda: SliderPlant(np.array([0.3, 0.3]), (-1.0, 1.0))),
    ):
        u = make_user(load_user("noisy-sweep"))
        assert isinstance(u, SimulatedUser)
        a = run(u, plant_of(), kind, 8.0, seed=11)["input"]
        b = run(u, plant_of(), kind, 8.0, seed=11)["input"]
        c = run(u, plant_of(), kind, 8.0, seed=12)["input"]
        np.testing.assert_array_equal(a, b)
        assert not np.array_equal(a, c)


# ---- menus -----------------------------------------------------------------------------------


def test_menu_picks_the_intended_preset():
    for preset in STYLES.presets:
        intent = SteadyIntent(preset.name, "", press=preset.press, pitch=preset.pitch)
        u = SimulatedUser(load_persona("careful"), intent, STYLES)
        for seed in range(5):
            u.reset(seed, "menu", DT)
            assert STYLES.presets[u.choose(list(STYLES.presets))] == preset
    # a step intent is chosen by its first style
    u = make_user(load_user("steps"))
    assert isinstance(u, SimulatedUser)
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
    out = u.act(view(0.0, 0.0, np.array([0.5, 0.0])))
    assert out is not None and out.shape == (2,)
    with pytest.raises(UnknownNameError, match="joystick"):
        u.reset(0, "joystik", DT)
