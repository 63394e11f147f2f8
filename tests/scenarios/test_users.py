"""User files: built-in users, inline personas and intents, and every error naming its field."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from acord_bench.errors import ConfigFileError, UnknownNameError
from acord_bench.scenarios.styles import load_styles
from acord_bench.scenarios.users import (
    UserSpec,
    builtin_personas,
    builtin_users,
    load_intent,
    load_persona,
    load_user,
    make_user,
    parse_user,
)

STYLES = load_styles()


def user_spec(name: str | Path) -> UserSpec:
    """The spec of a user file (a persona with an intent), not a recording's."""
    spec = load_user(name)
    assert isinstance(spec, UserSpec), spec
    return spec


def test_builtin_users_load_and_pair_personas_with_intents():
    names = builtin_users()
    assert set(names) == {
        "steady",
        "steps",
        "dots",
        "between",
        "sweep",
        "late-change",
        "return",
        "noisy-sweep",
        "laggy-return",
        "compensating",
    }
    assert {"careful", "noisy-pilot", "laggy-pilot"} <= set(builtin_personas())
    for name in names:
        spec = user_spec(name)
        assert spec.name == name and spec.description
        assert make_user(spec, STYLES).name == name
    assert user_spec("noisy-sweep").persona.p_noise == 0.15
    assert user_spec("laggy-return").persona.p_repeat == 0.8
    # the calibration persona (shared autonomy's fit) is no leaderboard user's
    assert "calibration" in builtin_personas()
    assert all(user_spec(n).persona.name != "calibration" for n in names)


# ---- files -----------------------------------------------------------------------------------


INLINE = """
[user]
name = "shaky"
[persona]
base = "careful"
motor_noise = 0.2
[intent]
kind = "steps"
steps = [{ at_s = 0.0, style = "light-tilted" }, { at_s = 2.5, style = "heavy-upright" }]
"""


def test_user_file_with_inline_persona_and_intent(tmp_path: Path):
    f = tmp_path / "shaky.toml"
    f.write_text(INLINE, encoding="utf-8")
    spec = user_spec(f)
    assert isinstance(spec, UserSpec) and spec.name == "shaky"
    assert spec.persona.motor_noise == 0.2
    assert spec.persona.crossover == load_persona("careful").crossover
    np.testing.assert_allclose(spec.intent.at(3.0), STYLES.get("heavy-upright").as_array())
    assert spec.intent.basis == "time"


def test_user_file_with_intent_file_beside_it(tmp_path: Path):
    (tmp_path / "swell.toml").write_text(
        '[intent]\nkind = "wide-narrow"\nnarrow = "light-tilted"\nwide = "heavy-tilted"\n'
        'period = 0.5\nwaveform = "square"\n',
        encoding="utf-8",
    )
    (tmp_path / "u.toml").write_text(
        '[user]\npersona = "careful"\nintent = "swell.toml"\n', encoding="utf-8"
    )
    spec = user_spec(str(tmp_path / "u.toml"))
    assert spec.name == "u" and spec.intent.name == "swell"
    assert spec.intent.at(0.0, 0.3)[0] == pytest.approx(0.008)


@pytest.mark.parametrize(
    ("text", "field", "words"),
    [
        ('[user]\npersona = "careful"\n', "user.intent", "missing"),
        ('[user]\nintent = "steps"\n', "user.persona", "missing"),
        ('[user]\npersona = "careful"\nintent = "steps"\ncolour = 1\n', "user.colour", "unknown"),
        ('[user]\nintent = "steps"\n[persona]\np_repeat = 1.5\n', "persona.p_repeat", "between"),
        (
            '[user]\nintent = "steps"\n[persona]\ncrossover_rad_s = "high"\n',
            "persona.crossover_rad_s",
            "number",
        ),
        (
            '[user]\nintent = "steps"\n[persona]\ngain = 2\n',
            "persona.gain",
            "did you mean 'crossover_rad_s'",
        ),
        (
            '[user]\nintent = "steps"\n[persona]\neffective_delay_s = 0.05\n',
            "persona.effective_delay_s",
            "cannot be shorter",
        ),
        (  # the file gives only the perception delay, past the default effective delay
            '[user]\nintent = "steps"\n[persona]\nbase = "careful"\nperception_delay_s = 0.3\n',
            "persona.perception_delay_s",
            "cannot be shorter",
        ),
        (
            '[user]\npersona = "careful"\n[intent]\nkind = "steady"\nstyle = "medium-uprigt"\n',
            "intent.style",
            "medium-upright",
        ),
        ('[user]\npersona = "careful"\n[intent]\nkind = "wiggle"\n', "intent.kind", "wide-narrow"),
        (
            '[user]\npersona = "careful"\n[intent]\nkind = "steps"\n'
            'steps = [{ at_s = 1.0, style = "light-upright" }]\n',
            "intent.steps[0].at_s",
            "start",
        ),
        (
            '[user]\npersona = "careful"\n[intent]\nkind = "wide-narrow"\n'
            'narrow = "light-upright"\nwide = "heavy-tilted"\nperiod_s = 4\n',
            "intent.wide",
            "pitch",
        ),
        (
            '[user]\npersona = "careful"\n[intent]\nkind = "wide-narrow"\n'
            'narrow = "heavy-upright"\nwide = "light-upright"\nperiod = 0.4\n',
            "intent.wide",
            "must press more than narrow",
        ),
        (
            '[user]\npersona = "careful"\n[intent]\nkind = "wide-narrow"\n'
            'narrow = "light-upright"\nwide = "light-upright"\nperiod = 0.4\n',
            "intent.wide",
            "must press more than narrow",
        ),
        ('[user]\npersona = "careful"\n', "user.intent", "missing (an intent name"),
        (
            '[user]\npersona = "careful"\n[intent]\nkind = "between"\n'
            "press_mm = 30\npitch_deg = 5\n",
            "intent.press_mm",
            "between",
        ),
        (
            '[user]\npersona = "careful"\n[intent]\nkind = "dots"\nstyle = "light-upright"\n',
            "intent.period",
            "missing",
        ),
        (
            '[user]\npersona = "careful"\nintent = "steps"\n[persona]\nrefractory_s = 1\n',
            "persona",
            "either",
        ),
        ("[persona]\nrefractory_s = 1\n", "user", "missing"),
        ('[user]\npersona = "careful"\nintent = "steps"\n[colour]\n', "colour", "unknown table"),
        ('[user]\npersona = "careful"\nintent = "stesp"\n', "user.intent", "'steps'"),
        ('[user]\npersona = "careful"\nintent = "absent.toml"\n', "user.intent", "no such"),
        ('[user]\nintent = "steps"\n[persona]\nbase = "carefull"\n', "persona.base", "careful"),
        ('[user]\nintent = "steps"\n[persona]\np_noise = nan\n', "persona.p_noise", "finite"),
        ('[user]\nintent = "steps"\npersona = ""\n', "user.persona", "non-empty"),
        ('[user]\nintent = "steps"\npersona = 3\n', "user.persona", "string"),
        ("user = 3\n", "user", "table"),
        (
            '[user]\npersona = "careful"\n[intent]\nkind = "between"\n'
            "height_mm = 3\npitch_deg = 5\n",
            "intent.height_mm",
            "did you mean 'press_mm'",
        ),
        (
            '[user]\npersona = "careful"\n[intent]\nkind = "steady"\nstyle = "light-upright"\n'
            "period_s = 2\n",
            "intent.period_s",
            "unknown field",
        ),
        (
            '[user]\npersona = "careful"\n[intent]\nkind = "steps"\n'
            'steps = [{ at_s = 0.0, style = "light-upright" }, { at_s = 2.0, styl = "x" }]\n',
            "intent.steps[1].styl",
            "did you mean 'style'",
        ),
        (
            '[user]\npersona = "careful"\n[intent]\nkind = "steps"\n'
            'steps = [{ at_s = 0.0, style = "light-upright" }, { at_s = 2.0, style = "x" }]\n',
            "intent.steps[1].style",
            "unknown style",
        ),
    ],
)
def test_malformed_user_files_name_the_file_and_field(
    tmp_path: Path, text: str, field: str, words: str
):
    f = tmp_path / "bad.toml"
    f.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigFileError) as info:
        load_user(f)
    assert info.value.field == field
    assert info.value.path == str(f)
    assert words in str(info.value)


def test_invalid_toml_and_missing_file(tmp_path: Path):
    f = tmp_path / "broken.toml"
    f.write_text("[user\nname = ", encoding="utf-8")
    with pytest.raises(ConfigFileError, match="not valid TOML"):
        load_user(f)
    with pytest.raises(ConfigFileError, match="no such user file"):
        load_user(str(tmp_path / "absent.toml"))


def test_unknown_names_suggest_close_matches(tmp_path, monkeypatch):
    with pytest.raises(UnknownNameError, match="steps"):
        load_user("stepz")
    with pytest.raises(UnknownNameError, match="careful"):
        load_persona("carefull")
    with pytest.raises(UnknownNameError, match="wide-narrow"):
        load_intent("wide-narow")
    # a folder given bare (no slash, no .toml) is said to be a folder, not an unknown name;
    # a built-in's name stays the built-in where a folder of that name is at hand
    folder = tmp_path / "mine"
    folder.mkdir()
    (tmp_path / "steady").mkdir()
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigFileError, match="is a folder, not a user file"):
        load_user("mine")
    assert load_user("steady").name == "steady"
    # a name inside a file is that file's error, at that field, with the same suggestion
    with pytest.raises(ConfigFileError, match="noisy-pilot") as info:
        parse_user('[user]\npersona = "noisy-pilt"\nintent = "steps"\n', source="u.toml")
    assert (info.value.path, info.value.field) == ("u.toml", "user.persona")


def test_a_user_file_changed_between_loads_is_read_anew(tmp_path: Path):
    # A worker loads a user once (issue 38): the spec is kept while its file holds the same
    # text; a file edited between two episodes' set-ups (at once, whatever its time stamp
    # says) must still give its new persona and intent, and a file made invalid must fail.
    f = tmp_path / "shaky.toml"
    f.write_text(INLINE, encoding="utf-8")
    first = user_spec(f)
    assert user_spec(f) is first  # kept: the file is unchanged
    f.write_text(INLINE.replace("motor_noise = 0.2", "motor_noise = 0.3"), encoding="utf-8")
    assert user_spec(f).persona.motor_noise == 0.3
    f.write_text(INLINE.replace("motor_noise = 0.2", 'motor_noise = "loud"'), encoding="utf-8")
    for _ in range(2):  # an invalid text raises every time it is read
        with pytest.raises(ConfigFileError, match="motor_noise"):
            user_spec(f)


def test_an_intent_file_changed_between_loads_is_read_anew(tmp_path: Path):
    swell = tmp_path / "swell.toml"
    text = (
        '[intent]\nkind = "wide-narrow"\nnarrow = "light-tilted"\nwide = "heavy-tilted"\n'
        'period = 0.5\nwaveform = "square"\n'
    )
    swell.write_text(text, encoding="utf-8")
    assert load_intent(swell).at(0.0, 0.3)[0] == pytest.approx(0.008)
    swell.write_text(
        text.replace('wide = "heavy-tilted"', 'wide = "medium-tilted"'), encoding="utf-8"
    )
    changed = load_intent(swell)
    assert changed.at(0.0, 0.3)[0] == pytest.approx(STYLES.get("medium-tilted").press)


SWELL = (
    '[intent]\nkind = "wide-narrow"\nnarrow = "light-tilted"\nwide = "heavy-tilted"\n'
    'period = 0.5\nwaveform = "square"\n'
)


def test_a_kept_user_is_read_anew_when_the_intent_file_it_names_changes(tmp_path: Path):
    # The user file stays as it is; the intent file beside it is edited (to a text of the same
    # length, at once), then removed: the kept spec must follow both.
    swell = tmp_path / "swell.toml"
    swell.write_text(SWELL, encoding="utf-8")
    user = tmp_path / "u.toml"
    user.write_text('[user]\npersona = "careful"\nintent = "swell.toml"\n', encoding="utf-8")
    first = user_spec(user)
    assert first.intent.at(0.0, 0.3)[0] == pytest.approx(STYLES.get("heavy-tilted").press)
    assert user_spec(user) is first
    swell.write_text(
        SWELL.replace('wide = "heavy-tilted"', 'wide = "medium-tilted"'), encoding="utf-8"
    )
    changed = user_spec(user)
    assert changed.intent.at(0.0, 0.3)[0] == pytest.approx(STYLES.get("medium-tilted").press)
    swell.unlink()
    with pytest.raises(ConfigFileError, match="no such intent file") as info:
        user_spec(user)
    assert (info.value.path, info.value.field) == (str(user), "user.intent")


def test_a_user_file_naming_what_is_no_intent_file_says_so_at_its_field(tmp_path: Path):
    """A user's ``intent`` that names a folder, a device, the user file itself or another
    user file; and an intent file given as the user: each error names the file and the field
    (the folder's named neither the user file nor its field, and read "a intent file")."""
    other = tmp_path / "other.toml"
    other.write_text('[user]\npersona = "careful"\nintent = "steps"\n', encoding="utf-8")
    (tmp_path / "swell.toml").write_text(SWELL, encoding="utf-8")
    user = tmp_path / "u.toml"
    cases = {
        str(tmp_path): (str(user), "user.intent", "is a folder, not an intent file"),
        "/dev/null": (str(user), "user.intent", "not an intent file"),
        "u.toml": (str(user), "user.intent", "names this file itself"),
        "other.toml": (str(other), "user", "this is a user file, not an intent file"),
    }
    for intent, (path, field, words) in cases.items():
        user.write_text(f'[user]\npersona = "careful"\nintent = "{intent}"\n', encoding="utf-8")
        with pytest.raises(ConfigFileError, match=words) as info:
            load_user(user)
        assert (info.value.path, info.value.field) == (path, field)
    with pytest.raises(ConfigFileError, match="this is an intent file, not a user file"):
        load_user(tmp_path / "swell.toml")


def test_a_kept_user_is_the_one_of_its_styles_and_of_what_its_name_names(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    from dataclasses import replace

    spec = user_spec("steps")
    assert user_spec("steps") is spec
    # other styles (an equal copy): a spec validated against them, equal
    other = replace(STYLES, presets=tuple(STYLES.presets))
    again = load_user("steps", other)
    assert again is not spec and again == spec
    # a file called "steps" where the user runs is read as a path, not the built-in name
    monkeypatch.chdir(tmp_path)
    (tmp_path / "steps").write_text(
        '[user]\nname = "mine"\npersona = "careful"\nintent = "dots"\n', encoding="utf-8"
    )
    mine = user_spec("steps")
    assert mine.name == "mine" and mine.intent.name == "dots"
    (tmp_path / "steps").unlink()
    assert user_spec("steps") is spec  # the built-in again, still kept


def test_the_kept_users_are_bounded(tmp_path: Path):
    from acord_bench.scenarios import users

    files = []
    for i in range(users.SPEC_CACHE_SIZE + 5):
        f = tmp_path / f"u{i}.toml"
        f.write_text('[user]\npersona = "careful"\nintent = "steps"\n', encoding="utf-8")
        files.append(f)
    specs = [user_spec(f) for f in files]
    assert len(users._SPECS) <= users.SPEC_CACHE_SIZE
    assert user_spec(files[-1]) is specs[-1]  # the latest kept
    assert user_spec(files[0]) == specs[0]  # the first loaded again, equal


def test_a_kept_user_is_checked_by_stamp_when_its_files_were_left_alone(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    from acord_bench import tomlfile
    from acord_bench.scenarios import file_checks

    swell, user = tmp_path / "swell.toml", tmp_path / "u.toml"
    swell.write_text(SWELL, encoding="utf-8")
    user.write_text('[user]\npersona = "careful"\nintent = "swell.toml"\n', encoding="utf-8")
    # Both left alone long enough before they are read (a file's change time cannot be set
    # back, so the wait is made zero).
    monkeypatch.setattr(file_checks, "SETTLED_NS", 0)
    read: list[str] = []
    real = tomlfile.read_toml_text

    def counted(path: Any, **kwargs: Any) -> str:
        if Path(str(path)).parent == tmp_path:  # this test's files (not the package's)
            read.append(str(path))
        return real(path, **kwargs)

    monkeypatch.setattr(tomlfile, "read_toml_text", counted)
    first = user_spec(user)
    assert sorted(read) == sorted([str(user), str(swell)])
    read.clear()
    assert user_spec(user) is first and read == []  # both left alone: their stamps tell
    # an edit (of the same length, so only the file's times tell) is seen at once, and a
    # file written just now is compared by its text
    monkeypatch.setattr(file_checks, "SETTLED_NS", 3_600_000_000_000)
    swell.write_text(
        SWELL.replace('wide = "heavy-tilted"', 'wide = "medium-tilted"'), encoding="utf-8"
    )
    changed = user_spec(user)
    assert changed.intent.at(0.0, 0.3)[0] == pytest.approx(STYLES.get("medium-tilted").press)
    read.clear()
    user_spec(user)
    assert str(swell) in read  # just written: compared by its text until it is reloaded


@pytest.mark.parametrize(
    ("text", "table", "words"),
    [
        (
            '[population]\nname = "p"\n[[plan]]\nkind = "preset"\nweight = 1.0\n',
            "population",
            "population:<this file>:<replication>:<index>",
        ),
        (
            '[scenario]\nname = "s"\n[shape]\npoints_mm = [[0, 0], [10, 0]]\n',
            "scenario",
            "give it as the scenario",
        ),
    ],
)
def test_another_kind_of_data_file_given_as_a_user_says_what_it_is(
    tmp_path: Path, text: str, table: str, words: str
):
    # a population or scenario file passed for --user used to be "unknown table" only
    f = tmp_path / "other.toml"
    f.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigFileError) as info:
        load_user(f)
    assert str(info.value).startswith(f"{f}: field '{table}': this is a {table} file")
    assert words in str(info.value)
