"""One live session (``acord-bench play``): a person gives a controller its own input in the
PyBullet GUI while the arm paints, in real time; the session is written as an episode
(``painting.png``, ``style.png``, ``scores.json``, ``trace.csv``) and a **recording**
(``recording.json``) that replays as a user (:mod:`acord_bench.scenarios.recorded_user`).

The episode runs through the one rollout with the leaderboard's seeds
(:meth:`EpisodeSeeds.derive`) and the protocol's env, so ``acord-bench episode --user
recording.json`` with the same controller, scenario, seed and protocol gives the same scores.
Here: the session (:func:`play`) and its pacing in real time (:class:`RealTime`,
:func:`real_time`). The person at the controls and the view's lines are
:mod:`acord_bench.human.live_user`, the preset board :mod:`acord_bench.human.preset_board`
(their names importable from here too).
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

import gymnasium as gym
import numpy as np

from acord_bench.errors import AcordBenchError, BadArgumentError
from acord_bench.human.live_user import (
    INSTRUCTIONS,
    MENU_INSTRUCTIONS,
    LiveUser,
    ended_early,
    style_line,
    style_lines,
)
from acord_bench.human.preset_board import preset_examples
from acord_bench.human.sources import InputSource
from acord_bench.provenance import Provenance
from acord_bench.scenarios.inputs import InputKind
from acord_bench.scenarios.recorded_user import Recording, scenario_digest, text_problem

# ---- real time --------------------------------------------------------------------------------


@dataclass(frozen=True)
class RealTimeRule:
    """When a paced session is **behind** real time (stored with every recording).

    Behind: its real-time factor (control-rate seconds per wall-clock second) is below
    ``min_factor`` times the speed asked, or one step took more than ``late_step`` periods
    (``control_dt / speed``). The live warning applies the same rule to the last ``window``
    steps, so it speaks while the person is still there.
    """

    min_factor: float = 0.9
    late_step: float = 2.0
    window: int = 20


#: The rule every session applies (docs/human_in_the_loop.md, "Real time").
REAL_TIME = RealTimeRule()


@dataclass
class RealTimeSummary:
    """How well a session kept real time, from its input stamps (see :func:`real_time`)."""

    speed: float | None  #: the pace asked (1 real time), None for unpaced (``--speed max``)
    #: control-rate seconds per wall-clock second (1.0: real time at speed 1); None when
    #: the stamps span no time (one step)
    factor: float | None
    worst_step_s: float  #: the longest wall-clock step
    median_step_s: float
    late_steps: int  #: steps over ``late_step`` periods
    behind: bool  #: by :class:`RealTimeRule`
    min_factor: float
    late_step: float
    warnings: list[float] = field(default_factory=list)  #: session times of live warnings

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def line(self) -> str:
        pace = "unpaced" if self.speed is None else f"asked {self.speed:g}x"
        verdict = (
            ("BEHIND real time" if self.behind else "kept real time")
            if self.speed is not None
            else "not paced"
        )
        factor = "n/a" if self.factor is None else f"{self.factor:.2f}x"
        return (
            f"real time: {factor} ({pace}); worst step "
            f"{1000 * self.worst_step_s:.0f} ms, median {1000 * self.median_step_s:.0f} ms, "
            f"{self.late_steps} late; {verdict}"
        )


def real_time(
    stamps: Sequence[float], control_dt: float, speed: float, rule: RealTimeRule = REAL_TIME
) -> RealTimeSummary:
    """The real-time summary of a session whose control steps began at wall-clock ``stamps``
    (seconds, one per step): factor = (steps - 1) x control_dt / the wall time they spanned.
    An unpaced session (``speed`` inf) is never behind."""
    gaps = np.diff(np.asarray(stamps, dtype=float))
    paced = math.isfinite(speed)
    if gaps.size == 0:
        return RealTimeSummary(
            speed if paced else None, None, 0.0, 0.0, 0, False, rule.min_factor, rule.late_step
        )
    span = float(gaps.sum())
    factor = gaps.size * control_dt / span if span > 0 else None
    worst = float(gaps.max())
    period = control_dt / speed if paced else math.inf
    late = int((gaps > rule.late_step * period).sum()) if paced else 0
    behind = paced and ((factor is not None and factor < rule.min_factor * speed) or late > 0)
    return RealTimeSummary(
        speed if paced else None,
        factor,
        worst,
        float(statistics.median(gaps.tolist())),
        late,
        bool(behind),
        rule.min_factor,
        rule.late_step,
    )


class RealTime(gym.Wrapper):
    """Pace an episode at ``speed`` x the control rate in wall-clock time and watch it.

    Step ``i`` is due ``i x control_dt / speed`` after the first; the wrapper sleeps until
    then. A session that fell behind by more than a period is not made to sprint to catch
    up: its schedule restarts from now (the time is lost, and counted). Whenever the last
    ``rule.window`` steps break ``rule`` it warns, once until it keeps time again: on
    ``warn`` (the console) and on the view's ``warn`` (the window), if it has one. The view's
    ``clock(text)``, if it has one, gets the session clock line a few times a second.
    ``clock`` and ``sleep`` are the wall clock (seconds) and the way to wait on it.
    """

    def __init__(
        self,
        env: gym.Env,
        *,
        speed: float = 1.0,
        rule: RealTimeRule = REAL_TIME,
        warn: Callable[[str], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        super().__init__(env)
        self.speed, self.rule, self.clock, self.sleep = check_speed(speed), rule, clock, sleep
        dt = getattr(env.unwrapped, "control_dt", None)
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not dt > 0:
            raise TypeError(
                "RealTime paces an env with a control period (control_dt, seconds above 0); "
                f"{type(env.unwrapped).__name__} has control_dt = {dt!r}"
            )
        #: the env's control period (s), fixed for the env's life
        self.control_dt = float(dt)
        self._warn = warn
        self.stamps: list[float] = []
        self.warnings: list[float] = []
        self._due = 0.0
        self._warned = False

    def _view(self, name: str) -> Callable[[str], None] | None:
        env: Any = self.env
        while env is not None:
            found = getattr(type(env), name, None)
            if found is not None:
                return getattr(env, name)
            env = getattr(env, "env", None)
        return None

    def reset(self, **kwargs: Any):
        out = self.env.reset(**kwargs)
        self.stamps, self.warnings, self._warned = [], [], False
        return out

    def step(self, action: Any):
        now = self.clock()
        if not self.stamps:
            self._due = now
        self.stamps.append(now)
        out = self.env.step(action)
        dt = self.control_dt
        if math.isfinite(self.speed):
            period = dt / self.speed
            self._due += period
            wait = self._due - self.clock()
            if wait > 0:
                self.sleep(wait)
            elif wait < -period:
                self._due = self.clock()  # lost time stays lost: no sprint to catch up
        self._watch(dt)  # unpaced: the clock line only (an unpaced session is never behind)
        return out

    def _watch(self, dt: float) -> None:
        n = len(self.stamps)
        recent = self.stamps[-self.rule.window :] + [self.clock()]
        now = real_time(recent, dt, self.speed, self.rule)
        t = n * dt
        if n % 5 == 0:
            show = self._view("clock")
            if show is not None:
                from acord_bench.human.view import clock_line

                show(clock_line(t, now.factor if len(recent) > self.rule.window // 2 else None))
        if now.behind and not self._warned and len(recent) > self.rule.window // 2:
            self._warned = True
            self.warnings.append(t)
            text = (
                f"behind real time at t = {t:.1f} s: the last {len(recent) - 1} steps ran "
                f"at {now.factor or 0.0:.2f}x, worst step {1000 * now.worst_step_s:.0f} ms "
                f"against {1000 * dt / self.speed:.0f} ms"
            )
            if self._warn is not None:
                self._warn(text)
            show = self._view("warn")
            if show is not None:
                show("BEHIND REAL TIME: " + text.split(": ", 1)[1])
        elif self._warned and not now.behind and len(recent) > self.rule.window:
            self._warned = False
            show = self._view("warn")
            if show is not None:
                show("")


def warm_up() -> None:
    """Do what is slow the first time before a session's clock runs, not in its first
    strokes or after its end: the paint's compiled stamps load (or compile) on their first
    use, which stalled a live session's first contact with the paper for seconds (a step
    marked late), and matplotlib, which draws ``style.png``, imports. Every session calls it
    (:func:`play`, before :class:`RealTime` takes its first stamp); a second call is cheap."""
    from acord_bench.scenarios.raster import stamp_swept_ellipse, stamp_swept_ellipses

    scratch = np.zeros((24, 24), dtype=bool)
    stamp_swept_ellipse(scratch, (6.0, 6.0), (12.0, 14.0), 3.0, 1.5, 0.4)
    stamp_swept_ellipses(scratch, (6.0, 6.0), (12.0, 14.0), (3.0, 1.5, 0.4), (4.0, 2.0, 0.6))
    import matplotlib  # the session's files only, never a window

    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401


@dataclass
class Session:
    record: Any
    recording: Recording
    out: Path


def play(
    controller: str,
    scenario: str,
    *,
    out: str | Path,
    source: InputSource | None = None,
    protocol: str = "paper",
    seed: int = 0,
    intent: str | None = None,
    gui: bool = True,
    speed: float = 1.0,
    questions: bool = True,
    questionnaire: Any = "paper",
    participant: str = "",
    name: str | None = None,
    stdin: TextIO | None = None,
    announce: Callable[[str], None] = print,
    make_view: Callable[[Any, Callable[[float, Mapping[str, Any]], str]], Any] | None = None,
    heading: str = "",
    warn: Callable[[str], None] | None = None,
    provenance: Provenance | None = None,
) -> Session:
    """Run one live session and write its files to ``out`` (see the module's docstring).

    The physics always runs in a DIRECT client; what the person sees is a **view**, a
    gymnasium wrapper around that env which draws each step and passes it through unchanged:
    the PyBullet GUI's (:class:`~acord_bench.human.view.GuiView`, with ``gui``), or
    ``make_view(env, status)``'s (the browser's, :mod:`acord_bench.human.web.live`;
    ``status(t, info)`` is the style line), or none (``gui=False``, a scripted source). A view
    may have ``cid`` (the PyBullet GUI client the input sources read), ``warn(text)`` and
    ``clock(text)`` (real-time lines, from :class:`RealTime`), ``show_menu(options, png,
    instructions)`` and ``screenshot(path)``. The session is paced by :class:`RealTime`
    outside the view, whatever the view. ``speed``: 1 is real time, 2 twice as fast,
    ``math.inf`` as fast as it goes. ``heading``: the view's first line (default: what to do
    with this controller). ``warn``: where a real-time warning goes (default: stderr).
    ``questions``: after the session, ask ``questionnaire``'s after-condition sections on
    the terminal (:func:`acord_bench.human.survey.ask_questions`; a name such as ``paper``, a
    file, or a loaded one),
    the recording written first, so the session is kept whatever happens to the answers.
    ``out`` must not hold a session already (a person's recording is never replaced) nor
    files acord-bench did not make. ``provenance``: the recording's versions (a study's, taken
    when it started; default: taken as this session starts).
    """
    from acord_bench.controllers.registry import make_controller
    from acord_bench.human.sources import gui_source
    from acord_bench.human.study_design import check_participant
    from acord_bench.human.survey import ask_questions, resolve_questionnaire
    from acord_bench.human.view import GuiView
    from acord_bench.protocol import load_protocol
    from acord_bench.provenance import capture_provenance
    from acord_bench.reports.episode_files import write_episode
    from acord_bench.rollout import EpisodeSeeds, rollout, score
    from acord_bench.scenarios.env import PaintingEnv
    from acord_bench.scenarios.styles import load_styles
    from acord_bench.scenarios.users import load_intent

    check_speed(speed)
    if participant:
        check_participant(participant)
    q = resolve_questionnaire(questionnaire) if questions else None
    user_name = name or f"{participant or 'person'}-{controller}-{Path(scenario).stem}"
    _check_texts(
        {
            "--controller": controller,
            "--scenario": str(scenario),
            "--protocol": str(protocol),
            "--intent": intent or "",
            "the session's name": user_name,
        }
    )
    out = session_folder(out)
    provenance = provenance or capture_provenance()  # the code of the session's start
    styles = load_styles()
    ctrl = make_controller(controller)
    kind = InputKind(ctrl.input_kind)
    if source is None:
        if not gui:
            raise AcordBenchError("without the GUI a session needs a scripted input (--script)")
        source = gui_source(kind)
    _check_texts({"the input source's name": source.name})
    the_intent = load_intent(intent, styles) if intent else None
    proto = load_protocol(protocol)
    # before the window opens and the clock runs: never in the session's first steps
    warm_up()
    env = PaintingEnv(scenario, **proto.env_kwargs())
    view: gym.Env | None = None
    try:
        if make_view is not None:
            view = make_view(env, style_line(the_intent))
        elif gui:
            view = GuiView(
                env, status=style_lines(the_intent), heading=heading or INSTRUCTIONS[kind]
            )
    except BaseException:
        env.close()
        raise
    cid = getattr(view, "cid", None)

    def on_menu(options: Sequence[Any]) -> None:
        png = preset_examples(scenario, options, out / "presets.png", seed=seed)
        announce(f"the presets, each as the tracer paints it: {png}")
        show_menu = getattr(view, "show_menu", None)
        if show_menu is not None:
            show_menu(options, png, MENU_INSTRUCTIONS)

    def console(text: str) -> None:
        print(f"acord-bench: warning: {text}", file=sys.stderr, flush=True)

    user = LiveUser(source, the_intent, cid=cid, on_menu=on_menu, name=user_name)
    paced = RealTime(view if view is not None else env, speed=speed, warn=warn or console)
    try:
        record = rollout(paced, ctrl, user, seeds=EpisodeSeeds.derive(seed))
        record.controller, record.user, record.seed = controller, user.name, seed
        record.scores = score(record, env, styles)
        timing = real_time(user.wall_t, float(env.control_dt), speed)
        timing.warnings = list(paced.warnings)
        record.config = {
            "controller_version": getattr(ctrl, "version", "1"),
            "controller_kwargs": {},
            "env_kwargs": {},
            "protocol": proto.name,
            "protocol_definition": proto.as_dict(),
            **record.config,
            "user_spec": user.name,
            "input_source": source.name,
        }
        screenshot = getattr(view, "screenshot", None)
        if screenshot is not None:
            screenshot(out / "screenshot.png")
    finally:
        if view is not None:
            view.close()
        env.close()
    if not user.t:  # a menu that could not be chosen from, a controller that failed at once
        raise AcordBenchError(
            f"the session ended before its first step ({record.failure or 'no step taken'}); "
            "nothing was recorded"
        )
    announce(timing.line())
    write_episode(record, out)
    recording = Recording(
        controller=controller,
        input_kind=kind.value,
        scenario=str(scenario),
        protocol=str(protocol),
        seed=int(seed),
        control_dt=float(env.control_dt),
        scenario_digest=scenario_digest(env.scenario),
        protocol_definition=proto.as_dict(),
        t=user.t,
        progress=user.progress,
        inputs=user.inputs,
        menu_choice=user.choice,
        name=user.name,
        participant=participant,
        intent=intent,
        source=source.name,
        versions=dict(provenance.versions),
        scores=_comparable(record.scores),
        extra={"resolution": record.resolution},
        started_at=user.started_at,
        wall_t=[round(v, 6) for v in user.wall_t],
        menu_wall_t=None if user.menu_wall_t is None else round(user.menu_wall_t, 6),
        realtime=timing.as_dict(),
    )
    recording.save(out / "recording.json")
    session = Session(record, recording, out)
    if q is not None:
        ask_questions(session.recording, out / "recording.json", q, stdin=stdin)
    return session


def _check_texts(texts: Mapping[str, str]) -> None:
    """What the recording stores as text must be storable: checked before the session, so a
    person's session never ends in a recording that cannot be written."""
    for what, text in texts.items():
        problem = text_problem(text)
        if problem:
            raise BadArgumentError(f"{what} {text[:80]!r} cannot be recorded: it {problem}")


def check_speed(speed: float) -> float:
    """A session's pace: a number above 0 (1 real time, 2 twice as fast), or ``math.inf``
    for as fast as it goes."""
    if (
        isinstance(speed, bool)
        or not isinstance(speed, (int, float))
        or math.isnan(speed)
        or speed <= 0
    ):
        raise BadArgumentError(
            f"speed must be above 0 (1 is real time, 2 twice as fast; "
            f"'max' as fast as it goes), got {speed!r}"
        )
    return float(speed)


#: A file only an acord-bench session writes: a folder holding it is a session's.
SESSION_FILES = ("paint.npz",)


def session_folder(out: str | Path) -> Path:
    """``out`` as a session's folder: new, empty, or one acord-bench made, and holding no
    recorded session yet (a person's recording is never replaced)."""
    from acord_bench.outputs import claim_folder

    out = Path(out)
    if (out / "recording.json").exists():
        raise BadArgumentError(
            f"{out} already holds a recorded session (recording.json); a "
            "person's session is never replaced: choose a new --out folder"
        )
    return claim_folder(out, ours_if=SESSION_FILES, can_force=False)


def _comparable(scores: Mapping[str, Any]) -> dict[str, Any]:
    """The scores a replay must reproduce (everything but the wall time)."""
    return {k: v for k, v in scores.items() if k != "wall_time_s"}


__all__ = [
    "ended_early",
    "INSTRUCTIONS",
    "MENU_INSTRUCTIONS",
    "REAL_TIME",
    "LiveUser",
    "RealTime",
    "RealTimeRule",
    "RealTimeSummary",
    "Session",
    "check_speed",
    "play",
    "preset_examples",
    "real_time",
    "session_folder",
    "style_line",
    "style_lines",
    "warm_up",
]
