"""The one rollout: every episode in acord-bench, of any env, runs through :func:`rollout`.

The leaderboard's episodes (:func:`run_episode`), ``acord-bench trace``, the speed
measurements, the evaluations of the learned controllers and the policies' evaluations during
training all call it; nothing else in the package steps an env (SB3's own training loop
aside). It drives a :class:`Controller` (a learned policy is wrapped in
:class:`PolicyController`) with an optional user (a simulated user, or
:class:`ScriptedInput` for a fixed input schedule), records each step, and returns one
:class:`EpisodeRecord`.

A controller that raises, returns NaN or the wrong shape ends its episode as a failure with
the reason (``controller_error: ...``); the painting so far is still scored.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from acord_bench.controllers.base import Controller, TaskInfo, UserInput
from acord_bench.rollout_checks import CONTROLLER_ERROR as CONTROLLER_ERROR
from acord_bench.rollout_checks import _check_action, _column, _diagnostics, _menu_choice
from acord_bench.rollout_definition import DEFINITIONS_KEPT as DEFINITIONS_KEPT
from acord_bench.rollout_definition import definition as _definition
from acord_bench.rollout_trace import FULL, PAINTING_FIELDS, SCORED, Trace, painting_fields
from acord_bench.rollout_trace import given_input as _given
from acord_bench.rollout_trace import painting_values as _painting_values
from acord_bench.scenarios.inputs import InputKind
from acord_bench.scenarios.perception import Seen
from acord_bench.seeding import Stream, episode_process, stream_seed

#: Prefix of the failure of an episode whose controller misbehaved.
_F64 = np.dtype(np.float64)


class User(Protocol):
    """What the rollout asks of a user (simulated, scripted or recorded).

    ``intended`` is the request at this point of the episode (``progress``: the fraction of
    the shape painted; time-based intents read ``t``); ``act`` sees only what a person sees.
    ``effort`` is the raw device measure so far.
    """

    effort: float

    def reset(self, seed: int, input_kind: InputKind, control_dt: float) -> None: ...
    def choose(self, options: list[Any]) -> int: ...
    def intended(self, t: float, progress: float) -> np.ndarray: ...
    def act(self, seen: Seen) -> UserInput: ...
    def diagnostics(self) -> Mapping[str, Any]: ...


@dataclass(frozen=True)
class EpisodeSeeds:
    """The seeds of the three parts of an episode that draw random numbers."""

    env: int
    user: int = 0
    controller: int = 0

    @classmethod
    def derive(cls, seed: int) -> EpisodeSeeds:
        """The leaderboard's scheme: streams of the episode seed (see :mod:`seeding`); an
        int's made once in a process (a sweep's worker runs each seed in many jobs)."""
        if type(seed) is int and cls is EpisodeSeeds:
            return _derived(seed)
        return cls(*(stream_seed(seed, s) for s in (Stream.ENV, Stream.USER, Stream.CONTROLLER)))


@lru_cache(maxsize=4096)
def _derived(seed: int) -> EpisodeSeeds:
    return EpisodeSeeds(
        *(stream_seed(seed, s) for s in (Stream.ENV, Stream.USER, Stream.CONTROLLER))
    )


@dataclass
class EpisodeRecord:
    """Everything one episode produced: outcome, per-step trace, painting, scores, config."""

    controller: str
    scenario: str
    user: str
    seed: int
    steps: int
    success: bool
    failure: str | None
    total_reward: float
    wall_time_s: float
    trace: dict[str, np.ndarray] = field(repr=False)
    final_info: dict[str, Any] = field(default_factory=dict, repr=False)
    paint: np.ndarray | None = field(default=None, repr=False)
    template: np.ndarray | None = field(default=None, repr=False)
    scores: dict[str, Any] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    effort: float = 0.0
    #: the resolved scenario (its fields, points included) and the canvas's m per pixel
    scenario_definition: dict[str, Any] | None = field(default=None, repr=False)
    resolution: float | None = None


class PolicyController(Controller):
    """A plain policy (observation -> action) as a controller without user input."""

    name = "policy"
    input_kind = InputKind.NONE

    def __init__(self, act: Callable[[np.ndarray], np.ndarray]) -> None:
        super().__init__()
        self._act = act

    def reset(self, task: TaskInfo | None, seed: int, choice: int | None = None) -> None:
        self.task = task

    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        return self._act(obs)


class ScriptedInput:
    """A user whose input is a fixed function of time (``inputs(t)``), and a fixed menu pick."""

    effort = 0.0

    def __init__(
        self,
        inputs: Callable[[float], UserInput],
        choice: int | None = None,
        name: str = "scripted",
    ) -> None:
        self.inputs, self.choice, self.name = inputs, choice, name

    def reset(self, seed: int, input_kind: InputKind, control_dt: float) -> None:
        pass

    def choose(self, options: list[Any]) -> int:
        if self.choice is None:
            raise ValueError("this scripted input has no menu choice")
        return self.choice

    def intended(self, t: float, progress: float) -> np.ndarray:
        return np.full(2, np.nan)

    def act(self, seen: Seen) -> UserInput:
        return self.inputs(seen.t)

    def diagnostics(self) -> Mapping[str, Any]:
        return {}


def _painting(env: Any) -> tuple[bool, bool]:
    """Whether ``env`` is a painting env, and whether it is one unwrapped with
    :class:`~acord_bench.scenarios.env.PaintingEnv`'s step (which takes a float32 action's
    floats, as those of its float64 copy)."""
    base = env.unwrapped
    if not (hasattr(base, "waypoints") and hasattr(base, "canvas")):
        return False, False
    from acord_bench.scenarios.env import PaintingEnv

    return True, env is base and type(env).step is PaintingEnv.step


def rollout(
    env: Any,
    controller: Controller,
    user: User | None = None,
    *,
    seeds: EpisodeSeeds,
    reset_options: Mapping[str, Any] | None = None,
    max_steps: int | None = None,
    record: bool = True,
    fields: Callable[[Mapping[str, Any]], Mapping[str, Any]] | None = None,
    check_actions: bool = True,
    timings: dict[str, float] | None = None,
    trace: str = FULL,
    copy_rasters: bool = True,
) -> EpisodeRecord:
    """Run one episode of ``env`` (reset here, not closed) and return its record.

    ``fields(info)`` picks what each step's info adds to the trace (default: the painting
    env's tip, style and contact; none for other envs). ``record=False`` keeps no trace
    (for speed measurements); ``trace="scored"`` keeps only the columns the scores read,
    without asking the controller and the user for their diagnostics (a sweep's: see
    :mod:`acord_bench.rollout_trace`). ``max_steps`` stops the episode early (``truncated``).
    ``check_actions`` turns a bad action into a ``controller_error`` failure; without it
    the env itself raises. ``timings``, when given, gets the seconds spent in each part
    added to it (``user``, ``controller``, ``env``, ``record``: the trace, its arrays made at
    the end included; see ``acord-bench perf``). ``copy_rasters=False`` gives the record the
    painting env's canvas raster and template themselves, not copies, for a caller that
    drops the env after the episode (:func:`run_episode`): the next reset clears that canvas.
    """
    painting, plain = _painting(env)
    if fields is None and painting:
        fields = painting_fields
    steps = Trace(painting, trace)  # checks ``trace`` before anything runs
    scored = trace == SCORED
    # a sweep's trace: the painting env's fields, one row a step in a layout made once
    scored_painting = record and scored and painting and fields is painting_fields
    scored_entries, add = (PAINTING_FIELDS,), steps.add
    as_is = scored_painting and plain  # a float32 action given to the env as it is
    started = time.perf_counter()
    obs, info = env.reset(seed=seeds.env, options=dict(reset_options) if reset_options else None)
    task = TaskInfo.from_env(env) if painting else None
    failure: str | None = None
    try:
        kind = InputKind(controller.input_kind)
    except (TypeError, ValueError):  # a plug-in's: its episode fails, not the sweep
        kinds = ", ".join(repr(k.value) for k in InputKind)
        failure = f"{CONTROLLER_ERROR}: input_kind {controller.input_kind!r} is not one of {kinds}"
        kind = InputKind.NONE
    dt = float(getattr(env.unwrapped, "control_dt", 0.05))
    choice = None
    if user is not None:
        user.reset(seeds.user, kind, dt)
        if kind is InputKind.MENU:
            choice, failure = _menu_choice(controller, user)
    if failure is None:
        try:
            # A non-painting env (the walker's evaluation) has no TaskInfo: the agents run
            # there never read it, and a painting controller always gets one.
            controller.reset(task, seeds.controller, choice)  # pyright: ignore[reportArgumentType]
        except (KeyboardInterrupt, SystemExit):  # Ctrl-C, an exit: not the plug-in's result
            raise
        except BaseException as exc:  # a plug-in's bug ends its episode, not the sweep
            failure = f"{CONTROLLER_ERROR}: reset raised {type(exc).__name__}: {exc}"

    no_entries: Mapping[str, Any] = {}
    # a user who sees and acts in one call (SimulatedUser.see_and_act: the same bits as
    # intended, Seen.from_info and act; the view made only where the user's eye glances)
    see_and_act = getattr(user, "see_and_act", None) if painting else None
    nan2 = np.full(2, np.nan)
    terminated = truncated = success = False
    total_reward, effort, step = 0.0, 0.0, 0
    # Each part's seconds (with ``timings``): summed here and added to ``timings`` at the end,
    # each lap one clock read and one addition.
    timed, perf = timings is not None, time.perf_counter
    clock = spent_user = spent_controller = spent_env = spent_record = 0.0
    while failure is None and not (terminated or truncated):
        if max_steps is not None and step >= max_steps:
            truncated = True
            break
        t = step * dt
        intended = nan2
        user_input: UserInput = None
        if timed:
            clock = perf()
        if user is not None:
            if see_and_act is not None:
                intended, user_input = see_and_act(t, info)
            elif painting:
                intended = user.intended(t, float(info["progress"]))
                user_input = user.act(Seen.from_info(t, info))
            else:
                user_input = user.act(Seen(t, 0.0, 0.0, 0.0, 0.0))
        if painting and type(info) is dict:  # seen: no need to cut its view (env_view)
            info.pop("view", None)
        if timed:
            now = perf()
            spent_user += now - clock
            clock = now
        try:
            raw_action = controller.act(obs, user_input)
        except (KeyboardInterrupt, SystemExit):  # Ctrl-C, an exit: not the plug-in's result
            raise
        except BaseException as exc:  # a plug-in raising GeneratorExit or its own BaseException too
            failure = f"{CONTROLLER_ERROR}: act raised {type(exc).__name__}: {exc}"
            break
        if check_actions:
            action, failure = _check_action(raw_action, as_is)
            if action is None:
                break
        else:
            action = raw_action
        if timed:
            now = perf()
            spent_controller += now - clock
            clock = now
        obs, reward, terminated, truncated, info = env.step(action)
        if timed:
            now = perf()
            spent_env += now - clock
            clock = now
        total_reward += float(reward)
        if user is not None:
            effort = float(user.effort)
        if scored_painting:  # the branches below for it, in one row (the same values)
            tip = info["tip_xy"]
            x, y = tip.tolist() if type(tip) is np.ndarray and tip.dtype is _F64 else tip[:2]
            add(
                scored_entries,
                [
                    x,
                    y,
                    info["press"],
                    info["pitch"],
                    info["in_contact"],
                    info["waypoint_index"],
                    intended[0],
                    intended[1],
                    nan2 if user_input is None else _given(user_input),
                ],
            )
        elif record:
            if fields is painting_fields:  # its values without its dict: the same entries
                env_keys, env_values = PAINTING_FIELDS, _painting_values(info)
            else:
                env_part = no_entries if fields is None else fields(info)
                env_keys, env_values = tuple(env_part), env_part.values()
            given = nan2 if user_input is None else _given(user_input)
            wanted = (intended[0], intended[1]) if painting else ()
            if scored:
                steps.add((env_keys,), [*env_values, *wanted, given])
            else:
                mine, failure = _diagnostics(controller)
                if failure is not None:
                    break
                users = no_entries if user is None else user.diagnostics()
                row = [t, *env_values, *wanted, given, action, reward, *mine.values()]
                row.extend(users.values())
                steps.add((env_keys, tuple(mine), tuple(users)), row)
        success = bool(info.get("success", False))
        failure = info.get("failure")
        step += 1
        if timed:
            spent_record += perf() - clock
    if failure is None and not success and painting:
        missed = int(info.get("missed_waypoints", 0))
        failure = "missed_waypoints" if terminated and missed else "timeout"
    wall = time.perf_counter() - started
    assembling = time.perf_counter()
    columns = {k: _column(v) for k, v in steps.columns().items()}
    if timings is not None:  # the trace's columns made arrays: part of recording it
        spent_record += time.perf_counter() - assembling
        for part, spent in (
            ("user", spent_user),
            ("controller", spent_controller),
            ("env", spent_env),
            ("record", spent_record),
        ):
            timings[part] = timings.get(part, 0.0) + spent
    base = env.unwrapped
    scenario = base.scenario.name if painting else str(getattr(base, "spec", None) or "")
    paint = template = None
    if painting:
        template = base.template.copy() if copy_rasters else base.template
        if base.paint_enabled:
            paint = base.canvas.paint.copy() if copy_rasters else base.canvas.paint
    return EpisodeRecord(
        controller=controller.name or type(controller).__name__,
        scenario=scenario,
        user=getattr(user, "name", "") if user is not None else "",
        seed=seeds.env,
        steps=step,
        success=success,
        failure=failure,
        total_reward=total_reward,
        wall_time_s=wall,
        trace=columns,
        # the last info less the canvas window (tens of kB; the painting is in the record)
        final_info={k: v for k, v in info.items() if k != "view"},
        paint=paint,
        template=template,
        config={"input_kind": kind.value, "menu_choice": choice},
        effort=effort,
        scenario_definition=_definition(base.scenario) if painting else None,
        resolution=float(base.canvas.resolution) if painting else None,
    )


def _lap(timings: dict[str, float], part: str, since: float) -> float:
    now = time.perf_counter()
    timings[part] = timings.get(part, 0.0) + (now - since)
    return now


def score(record: EpisodeRecord, env: Any, styles: Any = None) -> dict[str, Any]:
    """The metrics of a painted episode (:func:`acord_bench.metrics.episode_scores`)."""
    from acord_bench.metrics import episode_scores
    from acord_bench.scenarios.styles import load_styles

    base = env.unwrapped
    trace = record.trace
    if not trace and record.steps:
        raise ValueError("a record without a trace cannot be scored (rollout(record=False))")
    return episode_scores(
        base.canvas.paint,
        base.template,
        base.canvas.resolution,
        trace,
        styles or load_styles(),
        success=record.success,
        failure=record.failure,
        steps=record.steps,
        control_dt=base.control_dt,
        wall=record.wall_time_s,
        effort=record.effort,
        waypoints=base.waypoints,
        input_kind=record.config.get("input_kind", "none"),
        template_line_px=base.canvas.world_to_pixel(base.path),
    )


def run_episode(
    controller: Any,
    scenario: Any = "heart",
    user: Any = "steady",
    seed: int = 0,
    *,
    protocol: Any = "paper",
    env_kwargs: dict[str, Any] | None = None,
    controller_kwargs: dict[str, Any] | None = None,
    world: Any = None,
    timings: dict[str, float] | None = None,
    fields: Callable[[Mapping[str, Any]], Mapping[str, Any]] | None = None,
    trace: str = FULL,
) -> EpisodeRecord:
    """Run one scored leaderboard episode.

    ``controller``: a registered name, ``module:Class`` or a :class:`Controller` instance.
    ``scenario``: a name, a path or a :class:`Scenario`. ``user``: a name, a path or a
    ``UserSpec``. ``protocol``: ``paper`` (one painting policy moves x-y for every
    controller), ``open``, a protocol file or a :class:`Protocol`. The env, user and
    controller seeds are streams of ``seed``. ``world``: an open
    :class:`~acord_bench.scenarios.world.PaintingWorld` to borrow rather than build one
    (a sweep worker's; the scores are the same either way). ``timings``: as for
    :func:`rollout`, plus ``setup`` (controller, user and env) and ``scoring``. ``fields``:
    what each step adds to the trace, as for :func:`rollout` (it must keep
    :func:`painting_fields`' entries, which scoring reads). ``trace``: ``full`` or
    ``scored``, as for :func:`rollout` (the same scores either way).

    The process's global generators are seeded from ``seed`` first, and a working folder
    the controller changed is changed back when the episode ends
    (:func:`~acord_bench.seeding.episode_process`).
    """
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        raise ValueError(f"run_episode: seed must be a whole number, 0 or more, got {seed!r}")
    from acord_bench.controllers.registry import make_controller
    from acord_bench.protocol import Protocol, load_protocol
    from acord_bench.scenarios.env import PaintingEnv
    from acord_bench.scenarios.styles import load_styles
    from acord_bench.scenarios.users import load_user, make_user

    started = time.perf_counter()
    # the global generators seeded, a working folder the controller changed changed back
    with episode_process(seed):
        styles = load_styles()
        if isinstance(controller, Controller):
            ctrl = controller
            controller_name = ctrl.name or type(controller).__name__
        else:
            ctrl = make_controller(str(controller), **(controller_kwargs or {}))
            controller_name = str(controller)
        user_spec = user if not isinstance(user, (str, Path)) else load_user(str(user))
        user_name = getattr(user_spec, "name", str(user))
        sim_user = make_user(user_spec, styles)
        forgo = getattr(sim_user, "forgo_percepts", None)
        if trace == SCORED and forgo is not None:  # this call's own user: nothing reads them
            forgo()
        proto = protocol if isinstance(protocol, Protocol) else load_protocol(protocol)
        check = getattr(sim_user, "check_episode", None)
        if check is not None:  # a recording replays only on its own scenario and protocol
            check(scenario, proto, load_protocol)
        env = PaintingEnv(scenario, world=world, **{**proto.env_kwargs(), **(env_kwargs or {})})
        if timings is not None:
            _lap(timings, "setup", started)
        try:
            record = rollout(
                env,
                ctrl,
                sim_user,
                seeds=EpisodeSeeds.derive(seed),
                timings=timings,
                fields=fields,
                trace=trace,
                copy_rasters=False,  # the env is this call's own, closed below
            )
            record.controller, record.user, record.seed = controller_name, user_name, seed
            scoring = time.perf_counter()
            record.scores = score(record, env, styles)
            if timings is not None:
                _lap(timings, "scoring", scoring)
            record.config = {
                "controller_version": getattr(ctrl, "version", "1"),
                "controller_kwargs": controller_kwargs or {},
                "env_kwargs": env_kwargs or {},
                "protocol": proto.name,
                "protocol_definition": proto.as_dict(),
                **record.config,
                "user_spec": user_name,
            }
            return record
        finally:
            env.close()
