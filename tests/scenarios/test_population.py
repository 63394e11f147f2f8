"""Populations: participants drawn from distributions declared in a data file."""

from __future__ import annotations

import dataclasses
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.errors import BadArgumentError, ConfigFileError, UnknownNameError
from acord_bench.scenarios.intents import is_preset
from acord_bench.scenarios.population import load_population, parse_participant_ref, participant_ref
from acord_bench.scenarios.styles import load_styles
from acord_bench.scenarios.user_spec import UserSpec
from acord_bench.scenarios.users import load_user

MINIMAL = """
[population]
name = "tiny"
[persona]
effective_delay_s = { low = 0.2, high = 0.3 }
[[plan]]
kind = "preset"
weight = 1.0
"""


def user_spec(name: str | Path) -> UserSpec:
    """The spec of a user file (a persona with an intent), not a recording's."""
    spec = load_user(name)
    assert isinstance(spec, UserSpec), spec
    return spec


def test_a_participant_is_the_same_draw_every_time_and_another_is_another() -> None:
    pop = load_population("paper")
    a, again, other = pop.participant(2, 5), pop.participant(2, 5), pop.participant(2, 6)
    assert a.spec == again.spec
    assert a.spec.persona != other.spec.persona
    assert pop.participant(3, 5).spec.persona != a.spec.persona  # another study, another person


def test_the_paper_population_covers_every_plan_kind_and_every_preset() -> None:
    pop = load_population("paper")
    styles = load_styles()
    kinds: Counter[str] = Counter()
    presets: set[str] = set()
    for i in range(300):
        p = pop.participant(0, i)
        kinds[p.plan] += 1
        if p.plan == "preset":
            presets.add(p.spec.intent.preset)
    declared = {plan.kind for plan in pop.definition.plan}
    assert set(kinds) == declared
    assert presets == set(styles.names())
    # weights are respected: preset (3 of 11) drawn more often than sweep (1 of 11)
    assert kinds["preset"] > kinds["sweep"]
    between = [
        pop.participant(0, i).spec.intent
        for i in range(300)
        if pop.participant(0, i).plan == "between"
    ]
    assert between and not any(is_preset(b, styles, 0.0) for b in between)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(0, 10_000))
def test_every_draw_is_a_valid_persona_with_its_ranges(replication: int, index: int) -> None:
    pop = load_population("paper")
    p = pop.participant(replication, index)
    persona = p.spec.persona
    draws = pop.definition.persona.draws
    lo, hi = draws["effective_delay_s"].bounds
    assert lo <= persona.effective_delay <= hi
    assert persona.perception_delay <= persona.effective_delay
    request = p.spec.intent.at(0.0, 0.5)
    assert np.all(np.isfinite(request))


def test_a_participant_is_a_user_by_name() -> None:
    spec = user_spec("population:paper:1:4")
    assert spec.persona == load_population("paper").participant(1, 4).spec.persona
    assert parse_participant_ref(participant_ref("paper", 1, 4)) == ("paper", 1, 4)


@pytest.mark.parametrize(
    "ref", ["population:paper", "population:paper:x:1", "population:paper:-1:2", "population::1:2"]
)
def test_a_malformed_participant_name_says_how_to_write_one(ref: str) -> None:
    with pytest.raises(BadArgumentError, match="population:<population name or file>"):
        load_user(ref)


def test_an_unknown_population_names_the_known_ones() -> None:
    with pytest.raises(UnknownNameError, match="paper"):
        load_user("population:papr:0:1")


def test_a_population_file_by_path(tmp_path: Path) -> None:
    f = tmp_path / "tiny.toml"
    f.write_text(MINIMAL, encoding="utf-8")
    spec = user_spec(f"population:{f}:0:1")
    assert 0.2 <= spec.persona.effective_delay <= 0.3
    assert spec.intent.kind == "steady"


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        (
            "effective_delay_s = { low = 0.2, high = 0.3 }",
            "persona.effective_delay_ss",
            "effective_delay_s",
        ),
        (
            "effective_delay_s = { low = 0.4, high = 0.3 }",
            "persona.effective_delay_s.low",
            "above high",
        ),
        ("effective_delay_s = { low = 0.2, high = 9.0 }", "persona.effective_delay_s", "9.0"),
        ("effective_delay_s = { low = 0.2 }", "persona.effective_delay_s.high", "both low"),
    ],
)
def test_a_bad_population_file_names_file_and_field(
    tmp_path: Path, change: str, field: str, words: str
) -> None:
    text = MINIMAL.replace("effective_delay_s = { low = 0.2, high = 0.3 }", change)
    if field.endswith("_ss"):
        text = text.replace("effective_delay_s =", "effective_delay_ss =")
    f = tmp_path / "bad.toml"
    f.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigFileError) as info:
        load_population(f)
    assert str(f) in str(info.value)
    assert field in str(info.value)
    assert words in str(info.value)


def test_delays_that_cannot_combine_are_refused_at_load(tmp_path: Path) -> None:
    f = tmp_path / "delays.toml"
    f.write_text(
        MINIMAL.replace(
            "[persona]\n", "[persona]\nperception_delay_s = { low = 0.1, high = 0.25 }\n"
        ),
        encoding="utf-8",
    )
    with pytest.raises(ConfigFileError, match="effective_delay_s"):
        load_population(f)


#: A population whose [persona] draws both delays apart (0.1-0.15 s seen, 0.2-0.3 s in all),
#: with room for traits after it.
DELAYS = """
[population]
name = "delays"
[persona]
perception_delay_s = { low = 0.1, high = 0.15 }
effective_delay_s = { low = 0.2, high = 0.3 }
"""
PLAN = """
[[plan]]
kind = "preset"
weight = 1.0
"""
SLOW_EYE = """
[[trait]]
name = "slow-eye"
share = %s
perception_delay_s = { low = 0.3, high = 0.4 }
"""


@pytest.mark.parametrize(
    ("text", "field", "words"),
    [
        # the [persona] gives one delay, the other is the persona default (0.25 s)
        (
            "[population]\nname = 'd'\n[persona]\nperception_delay_s = { low = 0.2, high = 0.5 }",
            "persona.perception_delay_s",
            "the persona default: as low as 0.25",
        ),
        # a trait some participants have moves the perception delay past [persona]'s
        (DELAYS + SLOW_EYE % "0.5", "trait[0].perception_delay_s", "trait 'slow-eye': up to 0.4"),
        # a later trait lowers the effective delay of one who has the slow eye as well
        (
            DELAYS
            + SLOW_EYE % "0.5"
            + "effective_delay_s = { low = 0.5, high = 0.6 }\n"
            + "[[trait]]\nname = 'quick-hand'\nshare = 0.5\n"
            + "effective_delay_s = { low = 0.2, high = 0.25 }\n",
            "trait[1].effective_delay_s",
            "trait 'quick-hand': as low as 0.2",
        ),
    ],
)
def test_delays_that_a_participant_could_draw_crossed_are_refused_at_load(
    tmp_path: Path, text: str, field: str, words: str
) -> None:
    # Each file used to load, and then some of its participants (or all) failed when drawn,
    # blamed on a 'trait' field the file may not have: now the file itself is refused, at the
    # field it gives, saying where each delay comes from.
    f = tmp_path / "delays.toml"
    f.write_text(text + PLAN, encoding="utf-8")
    with pytest.raises(ConfigFileError) as info:
        load_population(f)
    message = str(info.value)
    assert message.startswith(f"{f}: field '{field}': ") and "\n" not in message
    assert words in message


@pytest.mark.parametrize(
    "traits",
    [
        # a trait that moves both delays keeps them apart
        SLOW_EYE % "0.5" + "effective_delay_s = { low = 0.5, high = 0.6 }\n",
        # one no participant has (share 0) changes nothing
        SLOW_EYE % "0.0",
        # one every participant has (share 1) and a later one that always follows it
        SLOW_EYE % "0.5"
        + "[[trait]]\nname = 'slow-hand'\nshare = 1.0\n"
        + "effective_delay_s = { low = 0.5, high = 0.6 }\n",
    ],
)
def test_traits_that_keep_the_delays_apart_load_and_every_draw_is_valid(
    tmp_path: Path, traits: str
) -> None:
    f = tmp_path / "delays.toml"
    f.write_text(DELAYS + traits + PLAN, encoding="utf-8")
    pop = load_population(f)
    for i in range(60):
        persona = pop.participant(0, i).spec.persona
        assert persona.perception_delay <= persona.effective_delay


def test_a_compensating_rule_range_that_leaves_the_intents_is_refused_at_load(
    tmp_path: Path,
) -> None:
    # return_s from 0: about one participant in a hundred drew an invalid intent, so the file
    # loaded and a study failed part way; now the range itself is refused
    f = tmp_path / "rule.toml"
    f.write_text(
        MINIMAL.replace(
            'kind = "preset"\nweight = 1.0',
            'kind = "compensating"\nweight = 1.0\nrule = { return_s = { low = 0.0, high = 1.0 } }',
        ),
        encoding="utf-8",
    )
    with pytest.raises(ConfigFileError, match=r"plan\[0\]\.rule\.return_s': must be between 0\.01"):
        load_population(f)


@pytest.mark.parametrize(
    ("plans", "field", "words"),
    [
        # a sweep of 10^12 keys tried to allocate 5 TiB (a MemoryError traceback per draw)
        (
            'kind = "sweep"\nweight = 1.0\nkeys = { low = 2, high = 1000000000000 }',
            "plan[0].keys.high",
            "at most 1000",
        ),
        (
            'kind = "steps"\nweight = 1.0\nchanges = { low = 1, high = 100000 }',
            "plan[0].changes.high",
            "at most 1000",
        ),
        (
            'kind = "dots"\nweight = 1.0\nlift_mm = { low = 2.0, high = 20.0 }',
            "plan[0].lift_mm",
            "between 0.5 and 10",
        ),
        # weights that each are finite but overflow together made every draw's choice NaN
        (
            'kind = "preset"\nweight = 1e308\n[[plan]]\nkind = "between"\nweight = 1e308',
            "plan[0].weight",
            "add up to a finite number",
        ),
    ],
)
def test_plan_sizes_and_weights_a_draw_cannot_use_are_refused_at_load(
    tmp_path: Path, plans: str, field: str, words: str
) -> None:
    f = tmp_path / "plans.toml"
    f.write_text(MINIMAL.replace('kind = "preset"\nweight = 1.0', plans), encoding="utf-8")
    with pytest.raises(ConfigFileError) as info:
        load_population(f)
    assert str(info.value).startswith(f"{f}: field '{field}': ")
    assert words in str(info.value)


def test_the_most_changes_a_plan_may_draw_are_drawn(tmp_path: Path) -> None:
    f = tmp_path / "plans.toml"
    f.write_text(
        MINIMAL.replace(
            'kind = "preset"\nweight = 1.0',
            'kind = "sweep"\nweight = 1.0\nkeys = { low = 1000, high = 1000 }',
        ),
        encoding="utf-8",
    )
    intent = load_population(f).participant(0, 0).spec.intent
    assert len(intent.points) == 1000 and intent.points[-1] == 1.0


def test_an_unknown_plan_kind_lists_the_kinds(tmp_path: Path) -> None:
    f = tmp_path / "kind.toml"
    f.write_text(MINIMAL.replace('kind = "preset"', 'kind = "zigzag"'), encoding="utf-8")
    with pytest.raises(ConfigFileError, match="unknown plan kind 'zigzag'.*preset"):
        load_population(f)


def test_a_compensating_plan_rule_names_only_the_kinds_fields(tmp_path: Path) -> None:
    f = tmp_path / "rule.toml"
    f.write_text(
        MINIMAL.replace(
            'kind = "preset"\nweight = 1.0',
            (
                'kind = "compensating"\nweight = 1.0\n'
                "rule = { extra_pitch_dg = { low = 10.0, high = 20.0 } }"
            ),
        ),
        encoding="utf-8",
    )
    with pytest.raises(ConfigFileError, match=r"plan\[0\]\.rule\.extra_pitch_dg.*extra_pitch_deg"):
        load_population(f)
    f.write_text(
        MINIMAL.replace(
            'kind = "preset"\nweight = 1.0',
            (
                'kind = "compensating"\nweight = 1.0\npreset_share = 1.0\n'
                "rule = { extra_pitch_deg = { low = 10.0, high = 20.0 } }"
            ),
        ),
        encoding="utf-8",
    )
    intent = load_population(f).participant(0, 0).spec.intent
    assert intent.kind == "compensating"
    assert 10.0 <= np.degrees(intent.extra_pitch) <= 20.0


def test_a_population_file_edited_between_loads_is_read_anew(tmp_path: Path) -> None:
    # a worker keeps a population while its file holds the same text: an edit (of the same
    # length, at once) gives the new population and its participants; a broken file fails
    f = tmp_path / "tiny.toml"
    f.write_text(MINIMAL, encoding="utf-8")
    ref = f"population:{f}:0:1"
    first = user_spec(ref)
    assert 0.2 <= first.persona.effective_delay <= 0.3
    assert load_population(f) is load_population(str(f))
    f.write_text(
        MINIMAL.replace("low = 0.2, high = 0.3", "low = 0.4, high = 0.5"), encoding="utf-8"
    )
    changed = user_spec(ref)
    assert 0.4 <= changed.persona.effective_delay <= 0.5
    f.write_text(MINIMAL.replace("low = 0.2", "low = 0.9"), encoding="utf-8")
    with pytest.raises(ConfigFileError, match="above high"):
        user_spec(ref)


def test_a_drawn_participant_is_kept_and_is_the_draw_itself() -> None:
    from acord_bench.scenarios import population

    ref = participant_ref("paper", 2, 5)
    kept = population.load_participant(ref)
    assert population.load_participant(ref) is kept
    assert kept == load_population("paper").participant(2, 5)  # the same draw, made anew
    other = dataclasses.replace(load_styles())  # equal styles, another object
    assert population.load_participant(ref, other) is not kept  # other styles: drawn for them
    for i in range(population.PARTICIPANT_CACHE_SIZE + 3):
        population.load_participant(participant_ref("paper", 0, i))
    assert len(population._PARTICIPANTS) <= population.PARTICIPANT_CACHE_SIZE


def _between(tmp_path: Path, distance: float, ranges: str = "") -> Path:
    f = tmp_path / "between.toml"
    f.write_text(
        MINIMAL.replace(
            'kind = "preset"\nweight = 1.0',
            f'kind = "between"\nweight = 1.0\nmin_preset_distance = {distance!r}\n{ranges}',
        ),
        encoding="utf-8",
    )
    return f


def test_a_between_plan_no_style_of_its_ranges_can_meet_is_refused_at_load(tmp_path: Path):
    # it was accepted, and its participants painted whatever the 100th draw was: a preset,
    # for ranges that hold one style, a preset's own
    with pytest.raises(ConfigFileError, match=r"min_preset_distance': 1 cannot be met.*0\.40"):
        load_population(_between(tmp_path, 1.0))
    one = "press_mm = { value = 5.0 }\npitch_deg = { value = 0.0 }\n"  # medium-upright
    with pytest.raises(ConfigFileError, match="the farthest is 0.000"):
        load_population(_between(tmp_path, 0.1, one))


def test_a_between_participant_is_never_a_preset_even_where_far_styles_are_rare(tmp_path):
    """Where hardly any style of the ranges is far enough (100 draws all land too near), the
    participant gets the far-enough style nearest its last draw, not that draw."""
    from acord_bench.scenarios.population_file import farthest_from_presets

    styles = load_styles()
    plan = load_population(_between(tmp_path, 0.1)).definition.plan[0]
    hardest = farthest_from_presets(plan, styles) - 1e-3
    pop = load_population(_between(tmp_path, hardest))
    presets = styles.normalise(styles.preset_array())
    for index in range(6):
        intent = pop.participant(0, index).spec.intent
        style = styles.normalise(np.array(intent.pair(0.0)))
        assert np.linalg.norm(presets - style, axis=1).min() >= hardest - 1e-3


def test_two_traits_of_one_name_are_refused(tmp_path: Path) -> None:
    # both were drawn and listed under one name in the participants' table
    trait = '[[trait]]\nname = "x"\nshare = 0.5\np_noise = {{ value = {} }}\n'
    f = tmp_path / "twins.toml"
    f.write_text(MINIMAL + trait.format(0.1) + trait.format(0.9), encoding="utf-8")
    with pytest.raises(ConfigFileError, match=r"trait\[1\]\.name': 'x' is the name of trait\[0\]"):
        load_population(f)
