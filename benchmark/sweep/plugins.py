"""Plug-in isolation: no plug-in controller's code runs in the sweep's own process (it holds the
store). Its version and fingerprint come from a child process of their own, under a time limit
and killed with its process group (:func:`plugin_metadata`); its episodes run only in worker
processes it shares with no other controller (:func:`_tenant`)."""

from __future__ import annotations

import contextlib
import json
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from acord_bench.sweep.job import Job


#: How long a plug-in's import and ``fingerprint()`` may take when a sweep is planned (s).
PLUGIN_METADATA_TIMEOUT_S = 60.0
_METADATA_SCRIPT = """
import sys
sys.path[:] = sys.argv[2:]  # the sweep's own path, as its workers get it (not -c's folder)
import json
from acord_bench.controllers.registry import controller_class, make_controller
from acord_bench.errors import AcordBenchError, CheckpointError
from acord_bench.sweep.plugins import source_digest
spec = sys.argv[1]
try:
    cls = controller_class(spec)
    make_controller(spec)  # a constructor that fails is the plug-in's, said before any episode
    try:
        fingerprint = str(cls.fingerprint())
    except CheckpointError as exc:
        fingerprint = f"unreadable: {exc}"
    code = source_digest(cls)
    out = {"version": str(getattr(cls, "version", "1")),
           "identity": f"{cls.__module__}:{cls.__qualname__}",
           "fingerprint": f"{fingerprint}|code:{code}" if code else fingerprint}
except AcordBenchError as exc:
    out = {"error": " ".join(str(exc).split()), "kind": type(exc).__name__}
except BaseException as exc:
    out = {"error": f"controller {spec!r}: {type(exc).__name__}: {exc}", "kind": "PluginError"}
sys.stdout.write("\\n@@acord-bench@@" + json.dumps(out) + "\\n")
"""


#: The most source files, and bytes, :func:`source_digest` reads of one plug-in's package.
SOURCE_FILES_READ, SOURCE_BYTES_READ = 2000, 50_000_000


def source_digest(cls: type) -> str:
    """sha256 (16 hex) of a plug-in class's source: every ``.py`` file of its top-level
    package (a module of its own: that file), so that an edited plug-in's episodes run again
    (its key held only its version and fingerprint, and old results came back for new code).
    Empty where the source cannot be read (a compiled or built-in module) or is past
    :data:`SOURCE_FILES_READ` files or :data:`SOURCE_BYTES_READ` bytes."""
    import hashlib
    import inspect
    import sys
    from pathlib import Path

    try:
        where = inspect.getsourcefile(cls)
    except TypeError:
        return ""
    if where is None:
        return ""
    path = Path(where).resolve()
    top = sys.modules.get(cls.__module__.split(".")[0])
    root = getattr(top, "__path__", None)  # a package: all of it, its helpers included
    files = [path]
    if root and cls.__module__.count("."):
        base = Path(next(iter(root))).resolve()
        files = sorted(base.rglob("*.py"))[: SOURCE_FILES_READ + 1]
        if len(files) > SOURCE_FILES_READ:
            return ""
        base_name = base
    else:
        base_name = path.parent
    digest, total = hashlib.sha256(), 0
    for f in files:
        try:
            data = f.read_bytes()
        except OSError:
            return ""
        total += len(data)
        if total > SOURCE_BYTES_READ:
            return ""
        digest.update(str(f.relative_to(base_name)).encode() + b"\0" + data + b"\0")
    return digest.hexdigest()[:16]


def plugin_metadata(spec: str, timeout: float | None = None) -> dict[str, str]:
    """A plug-in controller's version, identity and fingerprint, found in a child process of
    its own (with a wall-clock limit, and killed with anything it started, on the sweep's own
    ``sys.path`` as its workers get it), so that no plug-in code runs in the sweep's process;
    the plug-in is constructed there once too, so a constructor that fails is refused before
    any episode (not an error row of every one, run again at every sweep). Raises the
    plug-in's error as the parent would (an unknown name, an import that fails), or
    :class:`PluginError` on a hang."""
    import os
    import signal
    import subprocess
    import sys

    from acord_bench.errors import PluginError, UnknownNameError

    timeout = PLUGIN_METADATA_TIMEOUT_S if timeout is None else timeout
    proc = subprocess.Popen(
        [sys.executable, "-c", _METADATA_SCRIPT, spec, *sys.path],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
        text=True,
    )
    try:
        stdout, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        stdout = None
    finally:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, signal.SIGKILL)  # its children too
        proc.wait()
    if stdout is None:
        raise PluginError(
            f"controller {spec!r}: importing it, constructing it and asking its "
            f"fingerprint() took longer than {timeout:g} s; fix the plug-in (it should "
            "return at once)"
        )
    marker = "@@acord-bench@@"
    if marker not in stdout:
        raise PluginError(
            f"controller {spec!r}: its process ended (status {proc.returncode}) "
            "before it could say its version and fingerprint (sys.exit or a "
            "crash at import?); fix the plug-in"
        )
    out = json.loads(stdout.rsplit(marker, 1)[1])
    if "error" in out:
        if out.get("kind") == "UnknownNameError":
            from acord_bench.controllers.registry import available

            raise UnknownNameError("controller", spec, available())
        raise PluginError(out["error"])
    return {k: str(out[k]) for k in ("version", "identity", "fingerprint")}


def _tenant(job: Job) -> str:
    """Who may share a worker process with ``job``: the built-in controllers share; a
    plug-in shares only with itself, so its code can never patch the env, the scoring or
    anything else in the process that runs another controller's episode."""
    identity = job.controller_identity
    return "built-in" if identity.startswith("acord_bench.controllers.") else identity
