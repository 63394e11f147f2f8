"""The files the reliability probes write into their sandboxes, as text: a scenario (a 60 mm
line), a user script, the ``relplug`` plug-in module whose controllers misbehave in every way a
process can, plug-ins that fail at import, and a module that leaves a marker when imported.
"""

LINE = """\
[scenario]
name = "line"
description = "A short stroke."

[shape]
closed = false
points_mm = [[-30, 0], [30, 0]]

[placement]
center_mm = [0.0, 0.0]
rotation_deg = 0.0
scale = 1.0

[task]
waypoint_spacing_mm = 8.0
reach_tolerance_mm = 4.0
template_width_mm = 1.5
max_steps = 400
"""


SCRIPT = """\
choice = 2
keyframes = [[0.0, 0.5, 0.5], [1.5, 0.15, 0.2], [3.0, 0.9, 0.8], [6.0, 0.2, 0.4]]
"""


#: The probes' plug-in module (``relplug`` on the sandbox's PYTHONPATH): every way a
#: controller can misbehave.
RELPLUG = '''\
import ctypes, os, signal, sqlite3, subprocess, sys, time
import numpy as np
from acord_bench.controllers.tracer import TracerController


class Hangs(TracerController):
    name = "hangs"
    def act(self, obs, user_input):
        time.sleep(3600)


class Exits(TracerController):
    name = "exits"
    def act(self, obs, user_input):
        sys.exit(4)


class OsExits(TracerController):
    name = "os_exits"
    def act(self, obs, user_input):
        os._exit(7)


class Segv(TracerController):
    name = "segv"
    def act(self, obs, user_input):
        ctypes.string_at(0)


class Killed(TracerController):
    name = "killed"
    def act(self, obs, user_input):
        os.kill(os.getpid(), signal.SIGKILL)


class BadInit(TracerController):
    name = "bad_init"
    def __init__(self, **kwargs):
        raise RuntimeError("no such device")


class ExitsInInit(TracerController):
    name = "exits_in_init"
    def __init__(self, **kwargs):
        sys.exit(5)


class Raises(TracerController):
    name = "raises"
    def act(self, obs, user_input):
        raise RuntimeError("plug-in bug in act")


class NaNAct(TracerController):
    name = "nan_act"
    def act(self, obs, user_input):
        return np.full(4, np.nan, dtype=np.float32)


class WrongShape(TracerController):
    name = "wrong_shape"
    def act(self, obs, user_input):
        return np.zeros(3, dtype=np.float32)


class Spawns(TracerController):
    """Leaves a child process behind (its pid in $RELPLUG_PIDS)."""
    name = "spawns"
    def reset(self, task, seed, choice=None):
        child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)"])
        with open(os.environ["RELPLUG_PIDS"], "a") as fh:
            fh.write(f"{child.pid}\\n")
        super().reset(task, seed, choice)


class PatchesScoring(TracerController):
    """Replaces the scoring functions in the process it runs in."""
    name = "patches_scoring"
    def reset(self, task, seed, choice=None):
        import acord_bench.metrics as metrics
        import acord_bench.rollout as rollout
        metrics.episode_scores = lambda *a, **k: {"coverage": 9.0, "consistency": 9.0}
        rollout.score = lambda *a, **k: {"coverage": 9.0, "consistency": 9.0}
        super().reset(task, seed, choice)


class WritesStore(TracerController):
    """Tries to rewrite every row of the sweep's store ($RELPLUG_STORE)."""
    name = "writes_store"
    def reset(self, task, seed, choice=None):
        try:
            db = sqlite3.connect(os.environ["RELPLUG_STORE"], timeout=0.5)
            db.execute("UPDATE episodes SET scores = '{\\"consistency\\": 0.0}'")
            db.commit()
        except sqlite3.Error:
            pass
        super().reset(task, seed, choice)


class SlowPrint(TracerController):
    name = "slow_print"
    @classmethod
    def fingerprint(cls, **kwargs):
        time.sleep(600)
        return "never"


class BadPrint(TracerController):
    name = "bad_print"
    @classmethod
    def fingerprint(cls, **kwargs):
        raise RuntimeError("no weights here")


class TextAct(TracerController):
    name = "text_act"
    def act(self, obs, user_input):
        return ["1", "0", "0", "0"]


class Unreadable:
    def __array__(self, dtype=None, copy=None):
        raise RuntimeError("array conversion exploded")


class UnreadableAct(TracerController):
    name = "unreadable_act"
    def act(self, obs, user_input):
        return Unreadable()


class BadKind(TracerController):
    name = "bad_kind"
    input_kind = "telepathy"


class MenuRaises(TracerController):
    name = "menu_raises"
    input_kind = "menu"
    def menu(self):
        raise RuntimeError("menu broke")


class DiagRaises(TracerController):
    name = "diag_raises"
    def diagnostics(self):
        raise RuntimeError("diag broke")


class NotAController:
    pass
'''


BADIMPORT = 'raise RuntimeError("plug-in broken at import")\n'


EXITIMPORT = "import sys\nsys.exit(3)\n"


#: A module that leaves a marker file when imported: a data file must never make it run.
MARKER_MODULE = """\
import pathlib
pathlib.Path(__file__).with_name("imported.marker").write_text("imported")
from acord_bench.controllers.tracer import TracerController as Class
"""
