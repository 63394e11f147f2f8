"""Strict JSON files: read with every problem a :class:`~acord_bench.errors.ConfigFileError`
naming the file (a key given twice included, which Python's parser would keep silently), and
written atomically (:func:`write_json_atomic`: whole or not at all). Recordings, input scripts
and a study's files are read and written through them."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from acord_bench.errors import ConfigFileError
from acord_bench.outputs import write_text_atomic

#: No recording is near this large (a 10-minute session is about 1 MB); a bigger file is not
#: one, and reading it whole would only exhaust memory.
MAX_FILE_BYTES = 256 * 1024 * 1024


class _DuplicateKey(ValueError):
    def __init__(self, key: str) -> None:
        super().__init__(key)
        self.key = key


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:  # json.loads would keep the last silently
            raise _DuplicateKey(key)
        out[key] = value
    return out


def read_json(path: str | Path, *, what: str = "recording") -> Any:
    """A JSON file, parsed; every problem is a :class:`ConfigFileError` naming it.

    NaN and Infinity (which Python's parser takes) come back as floats for the schema to
    refuse at their field; a key given twice is refused here (the parser keeps the last)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigFileError(p, None, f"no such {what} file")
    try:
        if p.stat().st_size > MAX_FILE_BYTES:
            raise ConfigFileError(
                p, None, f"is larger than {MAX_FILE_BYTES >> 20} MiB; no {what} file is that large"
            )
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigFileError(p, None, f"cannot be read ({exc})") from None
    try:
        return json.loads(text, object_pairs_hook=_unique_keys)
    except _DuplicateKey as exc:
        raise ConfigFileError(p, exc.key, "is given twice (give each field once)") from None
    except json.JSONDecodeError as exc:
        raise ConfigFileError(p, None, f"not valid JSON ({exc})") from None
    except RecursionError:
        raise ConfigFileError(p, None, "not valid JSON (nested too deeply)") from None


def write_json_atomic(path: str | Path, data: Any) -> Path:
    """``data`` as strict JSON at ``path``, whole or not at all (a crash mid-write leaves the
    old file or none, never half a file), readable by its owner only (a recording is a
    person's input): :func:`acord_bench.outputs.write_text_atomic`."""
    text = json.dumps(data, indent=1, allow_nan=False) + "\n"
    return write_text_atomic(path, text, private=True)
