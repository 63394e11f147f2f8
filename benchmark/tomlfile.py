"""The one way acord-bench reads a TOML data file: parse it, validate it against a pydantic
model, and turn every problem into a :class:`~acord_bench.errors.ConfigFileError` that names the
file and the dotted field (``intent.steps[2].at_s``), never a pydantic or parser exception.

A file's schema is a tree of :class:`FileModel` classes (strict types, finite numbers, no
unknown fields). Field types for the common cases live here too: :data:`Number`,
:data:`Positive`, :class:`Between`, :data:`Name`, :data:`Pair`. Validators that need to reject a
value call :func:`fail`, optionally naming a sub-field (``fail("...", "user", "persona")``).

Use :func:`read_text` for TOML text, :func:`read_file` for a file on disk or in the package,
and :func:`validate` for data already parsed (a table of a larger file, say).
"""

from __future__ import annotations

import difflib
import math
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, TypeVar

from annotated_types import GroupedMetadata
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Strict,
    TypeAdapter,
    ValidationError,
    model_validator,
)
from pydantic_core import PydanticCustomError

from acord_bench.errors import ConfigFileError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

T = TypeVar("T")

#: The error type of :func:`fail`; its context may name sub-fields to append to the location.
_FAIL = "acord_config"


def fail(problem: str, *at: str | int) -> PydanticCustomError:
    """An error to raise from a validator: ``problem`` at the current field (or ``at`` below it)."""
    return PydanticCustomError(_FAIL, "{problem}", {"problem": problem, "at": list(at)})


class FileModel(BaseModel):
    """A table of a data file: strict types (no "1.5" for 1.5, no true for 1), finite numbers,
    and no unknown fields (with a hint for close or renamed ones)."""

    model_config = ConfigDict(strict=True, allow_inf_nan=False, extra="forbid", frozen=True)

    #: Field names this table used to have -> the name that replaced them (for the error only).
    renamed: ClassVar[dict[str, str]] = {}
    #: What one entry of this table is called in messages ("field", or "table" at top level).
    entry: ClassVar[str] = "field"
    #: A file's tables that make it this kind of file, and another kind's, by a table only
    #: it has -> what it is and what to give instead: a file of another kind given here
    #: (none of this kind's tables in it) is named so, not only as an unknown table.
    OWN_TABLES: ClassVar[tuple[str, ...]] = ()
    OTHER_FILES: ClassVar[dict[str, str]] = {}

    @model_validator(mode="before")
    @classmethod
    def _known_entries(cls, data: Any) -> Any:
        if isinstance(data, dict):
            allowed = cls.allowed_entries(data)
            for key in data:
                if key not in allowed:
                    raise fail(unknown_problem(cls.entry, key, allowed, cls.renamed), key)
        return data

    @classmethod
    def allowed_entries(cls, data: dict[str, Any]) -> list[str]:
        """The entries this table may hold (a subclass may narrow them by the data's kind);
        a file of another kind (:attr:`OTHER_FILES`) is refused as that kind."""
        if not any(table in data for table in cls.OWN_TABLES):
            for table, what in cls.OTHER_FILES.items():
                if table in data:
                    raise fail(f"this is {what}", table)
        return list(cls.model_fields)


def unknown_problem(
    entry: str, key: str, allowed: Sequence[str], renamed: dict[str, str] | None = None
) -> str:
    """ "unknown field 'x'; did you mean 'y'?", then the names allowed."""
    new = (renamed or {}).get(key)
    if new is not None and new in allowed:
        hint, why = f"; did you mean {new!r}?", "renamed; "
    else:
        # compared in lower case: TOML keys are case-sensitive, so [USER] is another table
        lowered = {str(a).lower(): a for a in allowed}
        close = difflib.get_close_matches(str(key).lower(), list(lowered), n=1, cutoff=0.6)
        hint, why = "", ""
        if close:
            match = lowered[close[0]]
            case = " (keys are case-sensitive)" if close[0] == str(key).lower() else ""
            hint = f"; did you mean {match!r}?{case}"
    return f"unknown {entry} {key!r}{hint} ({why}expected one of: {', '.join(sorted(allowed))})"


# ---- field types ------------------------------------------------------------------------------


#: The longest name a data file may give.
NAME_MAX = 200


def _check_name(value: str) -> str:
    """A name is one line of visible text: no NUL or other control characters, no invisible
    format characters (right-to-left overrides, zero-width joiners) that make a name read as
    another, and not longer than :data:`NAME_MAX`."""
    import unicodedata

    if not value.strip():
        got = "an empty string" if not value else f"only blanks ({len(value)} of them)"
        raise fail(f"must be a non-empty name, got {got}")
    if len(value) > NAME_MAX:
        raise fail(f"must be at most {NAME_MAX} characters, got {len(value)}")
    for ch in value:
        if unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"):
            raise fail(
                f"must be visible text: it holds the character U+{ord(ch):04X} "
                f"({unicodedata.name(ch, 'unnamed')}); remove it"
            )
    return value


def _check_positive(value: float) -> float:
    if value <= 0:
        raise fail(f"must be positive, got {value!r}")
    return value


def _check_positive_int(value: int) -> int:
    if value <= 0:
        raise fail(f"must be a positive whole number, got {value!r}")
    return value


def _check_pair(value: list[float]) -> list[float]:
    if len(value) != 2:
        raise fail(f"must be a list of 2 numbers, got {value!r}")
    return value


#: A finite number (an integer is taken as the same float; booleans and strings are not numbers).
Number = Annotated[float, Strict()]
#: A finite number above zero.
Positive = Annotated[float, Strict(), AfterValidator(_check_positive)]
#: A whole number above zero.
PositiveInt = Annotated[int, Strict(), AfterValidator(_check_positive_int)]
#: A non-empty string.
Name = Annotated[str, Strict(), AfterValidator(_check_name)]
#: Two finite numbers, ``[a, b]``.
Pair = Annotated[list[Number], AfterValidator(_check_pair)]


@dataclass(frozen=True)
class Between(GroupedMetadata):
    """A finite number in ``[lo, hi]``, as a field's metadata: ``Annotated[float,
    Between(0.0, 1.0)]`` (the field's type stays ``float`` for a type checker)."""

    lo: float
    hi: float

    def __iter__(self) -> Iterator[Any]:
        yield Strict()
        yield AfterValidator(self._check)

    def _check(self, value: float) -> float:
        problem = range_problem(value, self.lo, self.hi)
        if problem:
            raise fail(problem)
        return value


@cache
def between(lo: float, hi: float) -> Any:
    """A finite number in ``[lo, hi]``, as a type built at run time (a model made with
    ``create_model``); a class's field is ``Annotated[float, Between(lo, hi)]``."""
    return Annotated[float, Between(lo, hi)]


def finite_number(value: Any) -> bool:
    """Whether ``value`` is a finite int or float, not a bool (an int past float's range is
    not: ``math.isfinite(10**400)`` raises)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def range_problem(value: Any, lo: float, hi: float) -> str:
    """What is wrong with ``value`` as a finite number in ``[lo, hi]`` ("" if nothing)."""
    if not finite_number(value):
        text = repr(value)
        shown = text if len(text) <= 40 else f"{text[:20]}... ({len(text)} characters)"
        return f"must be a finite number, got {shown}"
    if not lo <= value <= hi:
        return f"must be between {lo:g} and {hi:g}, got {value!r}"
    return ""


# ---- reading ---------------------------------------------------------------------------------


def parse(text: str, source: str | Path) -> dict[str, Any]:
    """TOML text -> its tables; bad syntax is a :class:`ConfigFileError` naming ``source``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigFileError(source, None, f"not valid TOML ({exc})") from exc


def validate(
    schema: type[T],
    data: Any,
    source: str | Path,
    *,
    at: Sequence[str | int] = (),
    context: dict[str, Any] | None = None,
) -> T:
    """``data`` checked against ``schema`` (a :class:`FileModel` or any type pydantic knows).

    ``at`` is where ``data`` sits in the file (so that errors in a table validated on its own
    still name the full field); ``context`` reaches every validator as ``info.context``.
    """
    try:
        return _adapter(schema).validate_python(data, context=context)
    except ValidationError as exc:
        raise as_config_error(exc, source, at) from None


def read_text(
    schema: type[T], text: str, source: str | Path, *, context: dict[str, Any] | None = None
) -> T:
    """TOML text, parsed and validated; ``source`` is the file name errors give."""
    return validate(schema, parse(text, source), source, context=context)


def read_file(
    schema: type[T],
    path: str | Path | Traversable,
    *,
    source: str | None = None,
    what: str = "",
    context: dict[str, Any] | None = None,
) -> T:
    """A TOML file (on disk or a package resource), parsed and validated.

    ``source`` is the name errors give (default: the path); ``what`` names the kind of file in
    the error for a missing one ("no such scenario file").
    """
    return read_text(
        schema, read_toml_text(path, source=source, what=what), source or str(path), context=context
    )


#: The largest TOML file read (bytes): scenario, user and configuration files are a few kB;
#: a shape at the most points a file may list (:data:`.shapes.MAX_POINTS`) is about 3 MB.
MAX_TOML_BYTES = 16 * 1024 * 1024


def read_toml_text(
    path: str | Path | Traversable, *, source: str | None = None, what: str = ""
) -> str:
    """The text of a file, or a :class:`ConfigFileError` if there is none. A byte-order mark
    that an editor put at the start (Windows Notepad saves "UTF-8" so) is not part of the
    text: TOML would read it as a stray character on line 1."""
    node = Path(path) if isinstance(path, str) else path
    kind = f"{what} " if what else ""
    a = "an" if kind[:1] in tuple("aeio") else "a"  # "an intent file", "a user file"
    if not node.is_file():
        if node.is_dir():
            raise ConfigFileError(
                source or str(path),
                None,
                f"is a folder, not {a} {kind}file: give a .toml file's path",
            )
        if isinstance(node, Path) and node.exists():  # a device, a pipe, a socket
            raise ConfigFileError(
                source or str(path),
                None,
                f"is not a regular file (a device or a pipe?), not {a} {kind}file: give a .toml "
                "file's path",
            )
        raise ConfigFileError(source or str(path), None, f"no such {kind}file")
    try:
        if isinstance(node, Path) and node.stat().st_size > MAX_TOML_BYTES:
            raise ConfigFileError(
                source or str(path),
                None,
                f"is {node.stat().st_size:,} bytes, more than the {MAX_TOML_BYTES:,} {a} "
                f"{kind}file may be",
            )
        return node.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigFileError(source or str(path), None, f"cannot be read ({exc})") from exc


@cache
def _adapter(schema: Any) -> TypeAdapter[Any]:
    return TypeAdapter(schema)


# ---- errors ----------------------------------------------------------------------------------

_KINDS = {
    "float_type": "a number",
    "int_type": "a whole number",
    "int_from_float": "a whole number",
    "bool_type": "true or false",
    "string_type": "a string",
    "list_type": "a list",
    "tuple_type": "a list",
    "dict_type": "a table",
    "model_type": "a table",
    "model_attributes_type": "a table",
}


def dotted(loc: Sequence[str | int]) -> str:
    """``("intent", "steps", 2, "at_s")`` -> ``"intent.steps[2].at_s"``. A key the file made up
    is shown escaped where it holds invisible or control characters (terminal escapes,
    right-to-left marks), so an error message cannot rewrite the user's terminal."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            text = _visible(str(part))
            out += f".{text}" if out else text
    return out


def _visible(text: str) -> str:
    import unicodedata

    if all(unicodedata.category(ch)[0] != "C" and ch not in "\u2028\u2029" for ch in text):
        return text
    return text.encode("unicode_escape").decode("ascii")


def as_config_error(
    exc: ValidationError, source: str | Path, at: Sequence[str | int] = ()
) -> ConfigFileError:
    """The first problem of a pydantic error, as a :class:`ConfigFileError`."""
    err = exc.errors(include_url=False)[0]
    loc = [*at, *err["loc"]]
    ctx = err.get("ctx") or {}
    kind = err["type"]
    if kind == _FAIL:
        loc += ctx.get("at", [])
        problem = str(ctx["problem"])
    elif kind == "missing":
        problem = "missing (it is required)"
    elif kind in _KINDS:
        problem = f"must be {_KINDS[kind]}, got {err['input']!r}"
    elif kind == "finite_number":
        problem = f"must be a finite number, got {err['input']!r}"
    elif kind == "literal_error":
        problem = f"must be one of {ctx.get('expected')}, got {err['input']!r}"
    elif kind == "extra_forbidden":
        problem = "unknown field"
    else:
        problem = err["msg"]
    return ConfigFileError(source, dotted(loc) or None, problem)


__all__ = [
    "FileModel",
    "Name",
    "Number",
    "Pair",
    "Positive",
    "PositiveInt",
    "as_config_error",
    "between",
    "dotted",
    "fail",
    "finite_number",
    "parse",
    "range_problem",
    "read_file",
    "read_text",
    "read_toml_text",
    "unknown_problem",
    "validate",
]
