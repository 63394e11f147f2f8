"""User files: a persona paired with an intent, as the harness loads them by name or path.

Data files (TOML), shipped in ``data/`` beside this module:

- ``data/users/<name>.toml``: ``[user]`` with ``name``, ``description``, ``persona`` (a name from
  ``data/personas.toml``) and ``intent`` (a name from ``data/intents/``, or a path to an intent
  file, relative to the user file). Instead of ``user.persona`` a ``[persona]`` table may give
  the fields inline (``base = "careful"`` to start from a named persona); instead of
  ``user.intent`` an ``[intent]`` table may give the intent inline.
- ``data/personas.toml``: one table per persona, fields as in
  :data:`acord_bench.scenarios.personas.PERSONA_FIELDS`.
- ``data/intents/<name>.toml``: an ``[intent]`` table, as in
  :mod:`acord_bench.scenarios.intents`.

Every problem with a file is a :class:`~acord_bench.errors.ConfigFileError` naming the file
and the field (read through :mod:`acord_bench.tomlfile`); a built-in name that does not exist is
an :class:`~acord_bench.errors.UnknownNameError`.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from contextvars import ContextVar
from functools import cache, lru_cache
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

from pydantic import model_validator

from acord_bench import tomlfile
from acord_bench.errors import ConfigFileError, UnknownNameError
from acord_bench.scenarios.file_checks import FileRead, read_checked, unchanged
from acord_bench.scenarios.intent_file import IntentTable, intent_from
from acord_bench.scenarios.intents import Intent
from acord_bench.scenarios.personas import InlinePersonaTable, Persona, PersonasFile, persona_from
from acord_bench.scenarios.population import is_participant_ref, load_participant
from acord_bench.scenarios.recorded_user import (
    RecordedUser,
    RecordingSpec,
    is_recording_file,
    load_recording,
)
from acord_bench.scenarios.simulated_user import SimulatedUser
from acord_bench.scenarios.styles import StyleSpace, load_styles
from acord_bench.scenarios.user_spec import UserSpec

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

_PACKAGE = "acord_bench.scenarios"
_PERSONAS = "personas.toml"
#: How many loaded users :func:`load_user` keeps (a sweep worker's few, each checked).
SPEC_CACHE_SIZE = 32


def make_user(
    spec: UserSpec | RecordingSpec, styles: StyleSpace | None = None
) -> SimulatedUser | RecordedUser:
    """The user a spec describes: a simulated user, or a recording replayed."""
    if isinstance(spec, RecordingSpec):
        return RecordedUser(spec.recording, spec.intent, name=spec.name)
    return SimulatedUser(spec.persona, spec.intent, styles or load_styles(), name=spec.name)


# ---- the files' schemas -----------------------------------------------------------------------


class UserTable(tomlfile.FileModel):
    """The ``[user]`` table of a user file."""

    name: tomlfile.Name | None = None
    description: str = ""
    persona: tomlfile.Name | None = None
    intent: tomlfile.Name | None = None


class UserFile(tomlfile.FileModel):
    """A user file: ``[user]``, and optionally an inline ``[persona]`` and ``[intent]``."""

    entry: ClassVar[str] = "table"

    user: UserTable
    persona: InlinePersonaTable | None = None  # type: ignore[valid-type]
    intent: IntentTable | None = None

    OWN_TABLES: ClassVar[tuple[str, ...]] = ("user",)
    OTHER_FILES: ClassVar[dict[str, str]] = {
        "population": "a population file, not a user file: give one of its participants "
        "as the user, population:<this file>:<replication>:<index> (e.g. :0:0)",
        "scenario": "a scenario file, not a user file: give it as the scenario",
        "protocol": "a protocol file, not a user file: give it as the protocol (--protocol)",
    }

    @classmethod
    def allowed_entries(cls, data: dict[str, Any]) -> list[str]:
        if set(data) == {"intent"}:  # an intent file's one table, where a user's is due
            raise tomlfile.fail(
                "this is an intent file, not a user file: name it in a user file "
                '([user] intent = "PATH"), or give a built-in user',
                "intent",
            )
        return super().allowed_entries(data)

    @model_validator(mode="after")
    def _one_of_each(self) -> UserFile:
        for what in ("persona", "intent"):
            inline, named = getattr(self, what), getattr(self.user, what)
            if inline is not None and named is not None:
                raise tomlfile.fail(
                    f"give the {what} either as user.{what} or as a [{what}] table", what
                )
            if inline is None and named is None:
                article = "an" if what[0] in "aeiou" else "a"
                raise tomlfile.fail(
                    f"missing ({article} {what} name or a [{what}] table)", "user", what
                )
        return self


class IntentFile(tomlfile.FileModel):
    """An intent file: one ``[intent]`` table."""

    entry: ClassVar[str] = "table"

    intent: IntentTable

    OWN_TABLES: ClassVar[tuple[str, ...]] = ("intent",)
    OTHER_FILES: ClassVar[dict[str, str]] = {
        "user": "a user file, not an intent file: give it as the user (--users, --user); "
        "an intent file has one [intent] table",
        "scenario": "a scenario file, not an intent file: give it as the scenario",
        "population": "a population file, not an intent file: give it as --population",
        "protocol": "a protocol file, not an intent file: give it as the protocol (--protocol)",
    }


# ---- built-in names ---------------------------------------------------------------------------


@cache
def _data_root() -> Traversable:
    """The package's data folder: found once a process (``resources.files`` costs about
    0.1 ms a call, and loading a user asked for it twice an episode)."""
    return resources.files(_PACKAGE) / "data"


def _data(*parts: str) -> Traversable:
    node = _data_root()
    for part in parts:
        node = node / part
    return node


def _names(sub: str) -> list[str]:
    return list(_shipped_names(sub))


@lru_cache(maxsize=8)
def _shipped_names(sub: str) -> tuple[str, ...]:
    # The package's own data files: fixed while it runs, and listed for every episode a
    # worker sets up (a sweep names its user by name), so listed once.
    root = _data(sub)
    if not root.is_dir():
        return ()
    return tuple(sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml")))


def builtin_users() -> list[str]:
    """Names of the user files shipped with the package."""
    return _names("users")


def builtin_intents() -> list[str]:
    return _names("intents")


def builtin_personas() -> list[str]:
    return sorted(_personas())


# ---- loading ----------------------------------------------------------------------------------


def _is_path(text: str) -> bool:
    return text.endswith(".toml") or "/" in text or "\\" in text or os.path.isfile(text)


def _locate(
    kind: str, name_or_path: str | Path, sub: str, known: list[str], base: Path | None = None
) -> tuple[str, str, Path | None]:
    """The text of a built-in file by name or a file by path, its source label and folder."""
    text = str(name_or_path)
    if isinstance(name_or_path, Path) or _is_path(text):
        path = Path(text)
        if base is not None and not path.is_absolute():
            path = base / path
        return _read(path, None, kind), str(path), path.parent
    if text not in known:
        if os.path.isdir(text):  # a folder named like a name: said to be one, not unknown
            return _read(Path(text), None, kind), text, None
        raise UnknownNameError(kind, text, known)
    source = f"data/{sub}/{text}.toml (built-in)"
    return _read(_data(sub, f"{text}.toml"), source, ""), source, None


#: The files the load under way has read (:func:`load_user` keeps what it loaded with
#: them; None: no load is keeping a list).
_READS: ContextVar[list[FileRead] | None] = ContextVar("acord_bench_user_reads", default=None)
#: What :func:`load_user` loaded, by what it was asked (the name or path, whether a path,
#: the styles' id): the styles, the files read and the spec.
_SPECS: OrderedDict[tuple[str, bool, int], tuple[StyleSpace, tuple[FileRead, ...], UserSpec]] = (
    OrderedDict()
)


def _read(node: Path | Traversable, source: str | None, what: str) -> str:
    """The text of a user or intent file (:func:`tomlfile.read_toml_text`), noted with its
    stamp in the list of the load under way (:mod:`.file_checks`)."""
    reads = _READS.get()
    if reads is None:
        return tomlfile.read_toml_text(node, source=source, what=what)
    read = read_checked(node, source, what)
    reads.append(read)
    return read.text


def _stem(source: str) -> str:
    return Path(source.split(" ")[0]).stem


def load_user(
    name_or_path: str | Path, styles: StyleSpace | None = None
) -> UserSpec | RecordingSpec:
    """A built-in user by name (``steps``), a user file by path, a person's recording
    (``recording.json``, written by ``acord-bench play``), or a participant drawn from a
    population (``population:paper:0:3``, :mod:`acord_bench.scenarios.population`)."""
    if is_recording_file(name_or_path):
        return load_recording_user(name_or_path, styles)
    if is_participant_ref(name_or_path):  # a participant drawn from a population
        return load_participant(str(name_or_path), styles).spec
    # A sweep worker loads its user for every episode, almost always the same few: a load
    # is kept with every file it read (the user file, a named or linked intent file), and
    # given again while each file is unchanged (the same device, inode, size and
    # modification time for a file left alone before it was read, else the same text:
    # an edited file is read again). The spec is frozen.
    styles = styles or load_styles()
    text = str(name_or_path)
    key = (text, isinstance(name_or_path, Path) or _is_path(text), id(styles))
    kept = _SPECS.get(key)
    if kept is not None and kept[0] is styles and unchanged(kept[1]):
        _SPECS.move_to_end(key)
        return kept[2]
    reads: list[FileRead] = []
    token = _READS.set(reads)
    try:
        text, source, folder = _locate("user", name_or_path, "users", builtin_users())
        spec = parse_user(text, source=source, styles=styles, folder=folder)
    finally:
        _READS.reset(token)
    _SPECS[key] = (styles, tuple(reads), spec)
    _SPECS.move_to_end(key)
    while len(_SPECS) > SPEC_CACHE_SIZE:
        _SPECS.popitem(last=False)
    return spec


def load_recording_user(path: str | Path, styles: StyleSpace | None = None) -> RecordingSpec:
    """A recording as a user: replayed open loop, with the intent the person was given."""
    rec = load_recording(path)
    intent = None
    if rec.intent:
        intent = _in_file(str(path), "intent", load_intent, rec.intent, styles)
    name = rec.name or _stem(str(path))
    what = f"{rec.participant or 'a person'} with {rec.controller} on {rec.scenario}"
    return RecordingSpec(name, f"recorded session: {what}", rec, intent, str(path))


def parse_user(
    raw: dict[str, Any] | str,
    *,
    source: str = "<string>",
    styles: StyleSpace | None = None,
    folder: Path | None = None,
) -> UserSpec:
    """A user from parsed TOML (or TOML text); relative intent paths resolve from ``folder``."""
    styles = styles or load_styles()
    if isinstance(raw, str):
        f = _validated(UserFile, raw, source, styles)
    else:
        f = tomlfile.validate(UserFile, raw, source, context={"styles": styles})
    name = f.user.name or _stem(source)

    if f.persona is not None:
        base = (
            _in_file(source, "persona.base", load_persona, f.persona.base)
            if f.persona.base is not None
            else None
        )
        try:
            persona = persona_from(f.persona, name, base)
        except ValueError as exc:  # the two delays crossed: name the one this file gives
            gives_effective = "effective_delay_s" in f.persona.model_fields_set
            given = "effective" if gives_effective else "perception"
            raise ConfigFileError(source, f"persona.{given}_delay_s", str(exc)) from None
    else:
        persona = _in_file(source, "user.persona", load_persona, f.user.persona)

    if f.intent is not None:
        intent = intent_from(f.intent, styles, name)
    else:
        intent = _in_file(source, "user.intent", load_intent, f.user.intent, styles, folder)
    return UserSpec(name, f.user.description, persona, intent, source)


def _in_file(source: str, field: str, load: Any, *args: Any) -> Any:
    """``load(*args)`` for a name a file gives in ``field``: an unknown name or a missing file
    is that file's error, at that field."""
    try:
        return load(*args)
    except UnknownNameError as exc:
        raise ConfigFileError(source, field, str(exc)) from None
    except ConfigFileError as exc:
        if exc.field is None:  # the named file is not there or not a file one can read
            if exc.problem.startswith("no such"):
                raise ConfigFileError(source, field, f"{exc.problem}: {exc.path}") from None
            raise ConfigFileError(source, field, f"{exc.path} {exc.problem}") from None
        if exc.path == source:  # the file names itself (its own path as its intent)
            raise ConfigFileError(
                source, field, f"names this file itself, which is not {_KIND_OF.get(field, field)}"
            ) from None
        raise


#: What a file names in each field :func:`_in_file` loads it for (said where it names itself).
_KIND_OF = {
    "user.intent": "an intent file (one [intent] table)",
    "intent": "an intent file (one [intent] table)",
    "persona.base": "a persona",
    "user.persona": "a persona",
}


@lru_cache(maxsize=1)
def _personas() -> dict[str, Any]:
    source = f"data/{_PERSONAS} (built-in)"
    return tomlfile.read_file(PersonasFile, _data(_PERSONAS), source=source)


def load_persona(name: str) -> Persona:
    """A persona from ``data/personas.toml`` by name."""
    tables = _personas()
    if name not in tables:
        raise UnknownNameError("persona", name, tables)
    return persona_from(tables[name], name)


def load_intent(
    name_or_path: str | Path, styles: StyleSpace | None = None, base: Path | None = None
) -> Intent:
    """A built-in intent by name (``steps``) or an intent file by path."""
    styles = styles or load_styles()
    text, source, _ = _locate("intent", name_or_path, "intents", builtin_intents(), base=base)
    f = _validated(IntentFile, text, source, styles)
    return intent_from(f.intent, styles, _stem(source))


_Model = TypeVar("_Model", bound=tomlfile.FileModel)


@lru_cache(maxsize=64)
def _validated(schema: type[_Model], text: str, source: str, styles: StyleSpace) -> _Model:
    # A worker sets up a user for every episode, almost always from the same few files: the
    # parse and validation (about 1 ms) is a pure function of the text, its source label and
    # the styles, so it is done once per text. The model is frozen and what is built from
    # it (persona, intent) is made anew each time. A file whose text changes is parsed
    # again; an invalid one raises every time (lru_cache keeps no exceptions).
    return tomlfile.read_text(schema, text, source, context={"styles": styles})


__all__ = [
    "IntentFile",
    "UserFile",
    "UserSpec",
    "UserTable",
    "builtin_intents",
    "builtin_personas",
    "builtin_users",
    "load_intent",
    "load_persona",
    "load_recording_user",
    "load_user",
    "make_user",
    "parse_user",
]
