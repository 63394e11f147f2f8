"""Every error acord-bench raises on purpose, with a message that says how to fix it."""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from pathlib import Path


class AcordBenchError(Exception):
    """Base class: anything the user can fix from the message."""

    #: the command line's exit status for this error
    exit_code: int = 2


def _plural(noun: str) -> str:
    """English plural of a kind's last word ("probe class" -> "probe classes", "policy" ->
    "policies", "scenario" -> "scenarios")."""
    if noun.endswith(("s", "x", "z", "ch", "sh")):
        return noun + "es"
    if noun.endswith("y") and noun[-2:-1] not in ("a", "e", "i", "o", "u", ""):
        return noun[:-1] + "ies"
    return noun + "s"


class UnknownNameError(AcordBenchError, KeyError):
    """A controller, scenario, user or style name that is not registered."""

    def __init__(self, kind: str, name: str, known: Iterable[str]) -> None:
        self.kind, self.name, self.known = kind, name, sorted(known)
        # matched without case too: "HEART" is close to "heart"
        lowered = [k.lower() for k in self.known]
        near = difflib.get_close_matches(str(name).lower(), lowered, n=3, cutoff=0.5)
        close = [k for n in near for k in self.known if k.lower() == n][:3]  # best first
        hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        listing = ", ".join(self.known) if self.known else "(none)"
        super().__init__(f"unknown {kind} {name!r}.{hint} Known {_plural(kind)}: {listing}.")

    def __str__(self) -> str:  # KeyError would otherwise quote the whole message
        return str(self.args[0])


#: Prefix of the failure of an episode whose controller misbehaved (an exception, a bad
#: action or input kind): the episode's result, the controller's fault.
CONTROLLER_ERROR = "controller_error"


class ConfigFileError(AcordBenchError, ValueError):
    """A scenario, user or intent file that cannot be used; names the file and the field."""

    def __init__(self, path: str | Path, field: str | None, problem: str) -> None:
        self.path, self.field, self.problem = str(path), field, problem
        where = f"{self.path}: field '{field}'" if field else self.path
        super().__init__(f"{where}: {problem}")


class CheckpointError(AcordBenchError):
    """A policy file that is missing, truncated, tampered with or of the wrong kind."""


class SimulationError(AcordBenchError):
    """The physics world could not be set up (for example no GUI available)."""


class PluginError(AcordBenchError):
    """A controller plug-in that fails to import or to construct (its own exception inside)."""


class StoreError(AcordBenchError):
    """A results store that is in use by another sweep, damaged, or cannot be written."""


class SweepInterrupted(AcordBenchError):
    """Ctrl-C or SIGTERM during a sweep: what finished is kept; the next run resumes. Its
    exit status is the shell's for the signal: 130 for Ctrl-C (SIGINT), 143 for SIGTERM."""

    exit_code = 130

    def __init__(self, message: str, *, signal_number: int = 2) -> None:
        super().__init__(message)
        self.exit_code = 128 + signal_number

    @classmethod
    def of(cls, term: bool, ran: int, store: str | Path) -> SweepInterrupted:
        """A sweep stopped by SIGTERM (``term``) or Ctrl-C after ``ran`` episodes, kept in
        ``store``."""
        return cls(
            f"interrupted ({'SIGTERM' if term else 'Ctrl-C'}): the {ran} episode(s) finished "
            f"in this run are kept in {store}; run the same command again to resume",
            signal_number=15 if term else 2,  # SIGTERM, SIGINT
        )


class WorkerStartError(AcordBenchError):
    """A sweep's worker process that ended before its loop began: no episode ran in it, so
    it is the harness's failure, not the controller's (what finished is kept)."""


class BadArgumentError(AcordBenchError):
    """A command-line value out of its range (checked before anything runs)."""
