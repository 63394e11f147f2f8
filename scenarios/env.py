"""The painting task as a gymnasium environment (``acord_bench/Painting-v2``; ``-v1`` and
``-v0`` are the same env with the pass rules it had before, ``pass_rule="bisector"`` and
``"next-segment"``).

State, action and reward follow the paper's MDP (Section 4): the observation holds the brush
tip's position, orientation and velocity, the end-effector pose, the next waypoints and the
previous action; the action is the brush tip's velocity in x, y, height and pitch, each scaled
from [-1, 1]; the reward is the negative distance from the tip to the next waypoint. The
episode terminates when the last waypoint is reached or on a failure (the brush leaves the
workspace, the arm hits the table or itself, a joint limit, IK that cannot follow), and is
truncated at the scenario's ``max_steps``.

Units everywhere: metres, radians, seconds. ``height`` is the tip's height above the paper
(negative: pressed into it); ``pitch`` tilts the brush about the tip (positive: the handle
leans toward the robot).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from acord_bench.errors import ConfigFileError
from acord_bench.scenarios import env_args as defaults
from acord_bench.scenarios.arm_dynamics import ArmDynamics
from acord_bench.scenarios.env_args import action_floats, check_env_args
from acord_bench.scenarios.env_layout import put_away_template, scenario_layout, show_template
from acord_bench.scenarios.env_output import observation, step_info
from acord_bench.scenarios.env_reference import reference_path, reference_rates

# The MDP's action scale, observation layout and rewards, still importable from here.
from acord_bench.scenarios.env_spaces import DEFAULT_ACTION_SCALE as DEFAULT_ACTION_SCALE
from acord_bench.scenarios.env_spaces import FAILURE_REWARD as FAILURE_REWARD
from acord_bench.scenarios.env_spaces import RANDOM_SCENARIO as RANDOM_SCENARIO
from acord_bench.scenarios.env_spaces import ActionScale as ActionScale
from acord_bench.scenarios.env_spaces import observation_layout as observation_layout
from acord_bench.scenarios.env_view import StepView
from acord_bench.scenarios.env_view import settle as settle_view
from acord_bench.scenarios.paint import Brush, BrushParams, Canvas, Contact
from acord_bench.scenarios.paper_checks import check_reach_per_step
from acord_bench.scenarios.shapes import Scenario, load_scenario, random_scenario

# The pass rules, still importable from here.
from acord_bench.scenarios.waypoints import PASS_LINE_MIN_DEG as PASS_LINE_MIN_DEG
from acord_bench.scenarios.waypoints import PASS_RADIUS_FACTOR as PASS_RADIUS_FACTOR
from acord_bench.scenarios.waypoints import PASS_RULES as PASS_RULES
from acord_bench.scenarios.waypoints import WaypointTracker
from acord_bench.scenarios.waypoints import pass_normals as pass_normals
from acord_bench.scenarios.world import PaintingWorld


class PaintingEnv(gym.Env):
    """A Kinova Gen3 tracing a shape with a paint brush on paper.

    ``scenario`` is a built-in name, a path to a scenario file, a :class:`Scenario`, or
    ``"random"`` for a new generated shape at every reset (``reset(options={"scenario": s})``
    also switches shape).
    ``brush_kwargs`` go to :class:`BrushParams` (``drag=False`` turns bristle drag off),
    ``world_kwargs`` to :class:`PaintingWorld`; or ``world`` lends an open one (a sweep
    worker reuses one world for all its episodes; the env does not close it).
    ``arm="dynamic"`` steps the arm's physics after the IK's plan, the brush pushing back on
    the tip (``arm_dynamics``: the fields of :class:`ArmDynamics`); the default
    ``"kinematic"`` arm puts the tip exactly where IK says.
    ``paint=False`` skips the paint model (for learning code that does not score
    paintings); ``canvas_resolution`` is the paint raster's metres per pixel (0.5 mm).

    ``reference_speed`` (m/s) puts the x-y motion under the env's own painting policy, as the
    paper's protocol fixes it across conditions: the brush holds still for ``settle_s``
    seconds (the style is set before it moves off), then follows the shape's path at that
    constant speed through every waypoint and corner; the action's x and y are ignored and
    only its height and pitch rates act. The episode then lasts the same number of steps for
    every controller (unless one fails) and terminates when the path is done. Without it the
    action's x and y move the brush (the ``open`` protocol).

    Every episode, either way, counts a waypoint *reached* only when the tip came within the
    scenario's reach tolerance of it; success needs all of them (``info["missed_waypoints"]``
    counts the others). The controller's next waypoint moves on when the tip reaches it, or
    when the tip passes it within ``pass_radius_factor`` times the tolerance (1: only when
    reached, as training with ``--strict-reach`` does). ``reach_margin_mm`` (training's
    ``--reach-margin``) takes that much off every shape's tolerance, for reaching and passing
    alike. ``pass_rule`` says what "passes"
    means: ``"capped-bisector"`` (the default, ``Painting-v2``) is the half-plane switching
    rule of waypoint path following: the tip has crossed the line through the waypoint whose
    normal bisects the incoming and outgoing directions, but at a turn sharper than 90 deg
    that line stays 45 deg off the incoming segment (:func:`pass_normals`), so a tip within
    45 deg of the incoming segment, short of the waypoint, never counts as past it, whatever
    the corner's angle. ``"bisector"`` (``Painting-v1``) is the uncapped bisector, whose
    line at a hairpin lies within a degree or two of the incoming segment, so a tip on that
    segment, a fraction of a mm to the outgoing side, counted as past the apex up to
    ``pass_radius_factor`` tolerances short of it. ``"next-segment"`` (``Painting-v0``) is the rule
    before it: past the line perpendicular to the *next* segment, which at a corner of 90 deg
    or sharper lets a tip up to ``pass_radius_factor`` tolerances short of the corner, just
    inside the incoming segment, count as past it. ``info["progress"]`` is the fraction
    of the shape's length painted so far; ``info["view"]`` (a small window of the canvas and
    the red line around the brush), ``info["tip_xy"]``, ``info["lift"]`` and ``info["pitch"]``
    are what a person watching can see (:mod:`acord_bench.scenarios.perception`).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(
        self,
        scenario: str | Scenario = "heart",
        *,
        render_mode: str | None = None,
        paint: bool = True,
        control_dt: float = defaults.CONTROL_DT,
        action_scale: ActionScale = DEFAULT_ACTION_SCALE,
        lookahead: int = 2,
        start_height: float = 0.004,
        start_jitter: float = defaults.START_JITTER,
        max_steps: int | None = None,
        reference_speed: float | None = None,
        settle_s: float = defaults.SETTLE_S,
        brush_kwargs: dict[str, Any] | None = None,
        world_kwargs: dict[str, Any] | None = None,
        world: PaintingWorld | None = None,
        canvas_resolution: float = 0.0005,
        pass_radius_factor: float = PASS_RADIUS_FACTOR,
        pass_rule: str = "capped-bisector",
        reach_margin_mm: float = 0.0,
        arm: str = "kinematic",
        arm_dynamics: dict[str, Any] | None = None,
    ) -> None:
        check_env_args(
            world=world,
            world_kwargs=world_kwargs,
            render_mode=render_mode,
            render_modes=self.metadata["render_modes"],
            reference_speed=reference_speed,
            pass_radius_factor=pass_radius_factor,
            reach_margin_mm=reach_margin_mm,
            arm=arm,
            arm_dynamics=arm_dynamics,
            pass_rule=pass_rule,
            settle_s=settle_s,
            control_dt=control_dt,
            action_scale=action_scale,
            lookahead=lookahead,
            start_jitter=start_jitter,
            max_steps=max_steps,
        )
        dynamics = ArmDynamics.from_dict(arm_dynamics) if arm == "dynamic" else None
        # "random": a new generated shape at every reset (training never sees heart or house).
        self.randomise_shape = scenario == RANDOM_SCENARIO
        if self.randomise_shape:
            scenario = random_scenario(np.random.default_rng(0))
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        self.render_mode = render_mode
        self.paint_enabled = paint
        self.control_dt = control_dt
        self.action_scale = action_scale
        self.lookahead = lookahead
        self.start_height = start_height
        self.start_jitter = start_jitter
        self._max_steps_arg = max_steps
        self.reference_speed = reference_speed
        self.settle_steps = int(round(settle_s / control_dt))
        self.pass_radius_factor = float(pass_radius_factor)
        self.pass_rule = pass_rule
        self.reach_margin_mm = float(reach_margin_mm)
        self.layout = observation_layout(lookahead)

        world_kwargs = dict(world_kwargs or {})
        if "gui" not in world_kwargs and render_mode == "human" and not _display_available():
            # No display (a server, CI, gymnasium's check_env): the human mode renders nothing
            # rather than failing; the world runs DIRECT.
            import warnings

            warnings.warn(
                "render_mode='human' without a display (DISPLAY is not set): "
                "running without the PyBullet GUI",
                UserWarning,
                stacklevel=2,
            )
            world_kwargs["gui"] = False
        world_kwargs.setdefault("gui", render_mode == "human")
        # A borrowed world (a sweep worker's, reused across episodes) stays open on close():
        # every reset() puts the arm back from its home posture, so nothing of the last
        # episode carries over.
        self._owns_world = world is None
        if world is not None:
            world.lend(self)  # refused while another open env holds it
        self.world = world if world is not None else PaintingWorld(**world_kwargs)
        try:  # a world of its own make is closed if the env cannot be made on it
            self.arm = arm
            self.world.set_arm(arm, dynamics)
            self.brush = Brush(BrushParams(**(brush_kwargs or {})))
            self.canvas = Canvas(
                center_xy=self.world.paper_center,
                size_m=self.world.paper_size,
                resolution=canvas_resolution,
            )
            self._set_scenario(self.scenario)
        except BaseException:
            if self._owns_world:
                self.world.close()
            else:
                self.world.release(self)
            raise

        # The spaces are made when first read (a sweep's episode never reads them).
        self._spaces: dict[str, spaces.Space[Any]] = {}
        self._scale = action_scale.as_array()
        self._scale_list: list[float] = self._scale.tolist()
        #: the last info's view, uncut (:mod:`.env_view`): settled before the canvas changes
        self._open_view: StepView | None = None
        self._reset_state()

    def _set_scenario(self, scenario: Scenario) -> None:
        # The path, waypoints and template raster: the same few shapes every episode on a
        # worker, laid out once per process (copies here); the path is the one to check.
        # The path is checked to fit on the paper before it is cut into waypoints.
        # Everything checked before anything is switched: a shape refused here leaves the env
        # on the one it had (a refused reset(options={"scenario": ...}) used to leave it half
        # switched, the new shape's waypoints against the old one's tracker).
        world = self.world
        layout = scenario_layout(
            scenario, world.paper_center, self.canvas, paper_size=world.paper_size
        )
        if not self.reach_margin_mm < scenario.reach_tolerance_mm:
            raise ValueError(
                f"reach_margin_mm = {self.reach_margin_mm:g} leaves nothing of "
                f"{scenario.name!r}'s reach tolerance "
                f"({scenario.reach_tolerance_mm:g} mm)"
            )
        tolerance = (scenario.reach_tolerance_mm - self.reach_margin_mm) / 1000.0
        if self.reference_speed is not None:
            check_reach_per_step(scenario, tolerance, self.reference_speed * self.control_dt)
        self.scenario, self._tolerance = scenario, tolerance
        self.max_steps = (
            self._max_steps_arg if self._max_steps_arg is not None else scenario.max_steps
        )
        self.path, self.waypoints, self.template = layout.path, layout.waypoints, layout.template
        show_template(self.world, self.path, scenario.template_width_mm / 1000.0)
        #: the waypoints reached, the next one, the pass rule (:mod:`.waypoints`)
        self.tracker = WaypointTracker(
            self.waypoints, self._tolerance, self.pass_rule, self.pass_radius_factor
        )

    def _reset_state(self) -> None:
        #: why the episode is over ("terminated", "truncated"), or None while it runs
        self._ended: str | None = None
        self.steps = 0
        self.tracker.clear()
        self._previous = [0.0, 0.0, 0.0, 0.0]
        self.failure: str | None = None
        self._touching: bool | None = None  # whether the brush touched, None before a step
        self.progress = 0.0
        self.reference: np.ndarray | None = None
        self._reference_list: list[list[float]] | None = None
        # The reference policy's action x and y at each step (the step's expressions, once).
        self._reference_rates: list[tuple[float, float]] = []

    # gymnasium's Env declares its spaces as attributes; a read-write property is one to every
    # reader and writer (gymnasium's own Wrapper makes them properties so), which pyright's
    # override rule does not see.
    @property
    def observation_space(self) -> spaces.Space[Any]:
        """The observation's Box: every entry is physically bounded well inside +-10 (metres,
        m/s, rad, unit quaternion). Made when first read (this env's own, as gymnasium's
        spaces are: each has its own random numbers for ``sample``); assignable."""
        space = self._spaces.get("observation")
        if space is None:
            n_obs = self.layout["progress"].stop
            space = spaces.Box(-10.0, 10.0, shape=(n_obs,), dtype=np.float32)
            self._spaces["observation"] = space
        return space

    @observation_space.setter
    def observation_space(self, space: spaces.Space[Any]) -> None:  # pyright: ignore[reportIncompatibleVariableOverride]
        self._spaces["observation"] = space

    @property
    def action_space(self) -> spaces.Space[Any]:
        """The action's Box, [-1, 1] on each of the four rates (:class:`ActionScale`); made
        when first read, as :attr:`observation_space`."""
        space = self._spaces.get("action")
        if space is None:
            space = self._spaces["action"] = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        return space

    @action_space.setter
    def action_space(self, space: spaces.Space[Any]) -> None:  # pyright: ignore[reportIncompatibleVariableOverride]
        self._spaces["action"] = space

    @property
    def last_contact(self) -> Contact | None:
        """What the brush did in the last step (None before the first, or without paint)."""
        return None if self._touching is None else self.brush.last_contact()

    @property
    def waypoint_index(self) -> int:
        """The waypoint the tip heads for (``len(waypoints)`` once the path is done)."""
        return self.tracker.index

    @waypoint_index.setter
    def waypoint_index(self, index: int) -> None:
        self.tracker.index = index

    @property
    def reached(self) -> np.ndarray:
        """Which waypoints the tip has reached (read it, do not write it)."""
        return self.tracker.reached

    @property
    def previous_action(self) -> np.ndarray:
        """The last action as it acted (clipped; the reference policy's x-y), (4,)."""
        return np.array(self._previous)

    # -- gymnasium API -------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if self._ended == "closed" or self.world.closed:
            raise RuntimeError("reset() of a closed env: make a new one")
        super().reset(seed=seed)
        self._settle_view()  # the canvas is cleared below
        options = options or {}
        if "scenario" in options:
            given = options["scenario"]
            self._set_scenario(given if isinstance(given, Scenario) else load_scenario(given))
        elif self.randomise_shape:
            self._set_scenario(random_scenario(self.np_random))
        self._reset_state()
        self.canvas.clear()
        self.brush.reset()
        jitter = self.np_random.uniform(-self.start_jitter, self.start_jitter, size=2)
        start_pitch = float(options.get("pitch", 0.0))
        start_xy = self.waypoints[0] + jitter
        self.world.reset(start_xy, self.start_height, start_pitch)
        # The first waypoint is where the brush starts; tracing begins at the second.
        self.tracker.start()
        if self.reference_speed is not None:
            self.reference = reference_path(
                self.waypoints, start_xy, self.reference_speed, self.control_dt, self.settle_steps
            )
            points: list[list[float]] = self.reference.tolist()
            self._reference_list = points
            self._reference_rates = reference_rates(
                self.reference, self.control_dt, self._scale_list[0], self._scale_list[1]
            )
            # The file's own step limit must hold the path; an explicit one truncates it.
            if self._max_steps_arg is None and len(self.reference) > self.max_steps:
                raise ConfigFileError(
                    self.scenario.source,
                    "task.max_steps",
                    f"{self.max_steps} steps cannot hold scenario {self.scenario.name!r}: its "
                    f"reference path takes {len(self.reference)} steps at "
                    f"{self.reference_speed * 1000:g} mm/s from this seed's start; raise "
                    f"task.max_steps to at least {len(self.reference)} (a few more covers every "
                    "start)",
                )
        return self._observation(), self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._ended is not None:
            if self._ended == "closed":
                raise RuntimeError("step() on a closed env: make a new one")
            raise RuntimeError(
                f"step() after the episode {self._ended}: call reset() to start a new one"
            )
        # Four numbers: Python floats from here on (the same IEEE operations as numpy's on
        # (4,) arrays, without a numpy call's overhead for each).
        if type(action) is np.ndarray and action.shape == (4,) and action.dtype.char in "fd":
            ax, ay, az, ap = action.tolist()  # float32 or float64: as astype(float) makes them
        else:
            ax, ay, az, ap = action_floats(action)
        # Finite: strictly between the infinities (false for a NaN).
        inf = math.inf
        if not (-inf < ax < inf and -inf < ay < inf and -inf < az < inf and -inf < ap < inf):
            raise ValueError(f"action must be finite, got {np.asarray([ax, ay, az, ap])}")
        # Clipped to [-1, 1] (np.clip's value: the action is finite).
        ax = -1.0 if ax < -1.0 else 1.0 if ax > 1.0 else ax
        ay = -1.0 if ay < -1.0 else 1.0 if ay > 1.0 else ay
        az = -1.0 if az < -1.0 else 1.0 if az > 1.0 else az
        ap = -1.0 if ap < -1.0 else 1.0 if ap > 1.0 else ap
        sx, sy, sz, sp = self._scale_list
        dt = self.control_dt
        steps = self.steps
        reference = self._reference_list
        if reference is not None:
            # The reference painting policy moves x-y; the controller's x and y are ignored.
            rates = self._reference_rates
            ax, ay = rates[steps if steps < len(rates) else len(rates) - 1]
        world = self.world
        # The env's own numbers, finite and dt > 0 (checked in __init__): the unchecked move.
        failure = world._move(ax * sx, ay * sy, az * sz, ap * sp, dt)
        self.steps = steps = steps + 1
        self._previous = [ax, ay, az, ap]
        tx, ty, tz = world._tip  # world.tip_values(), read here
        tracker = self.tracker
        if self.paint_enabled:
            pitch = world._pitch
            # The handle leans from the tip toward the robot (-x) at pitch >= 0, away from it
            # otherwise (the brush never yaws). The brush's step and, in the same compiled
            # call, the tracker's update; the window a person sees is cut where it is read
            # (:mod:`.env_view`), the last step's first if anything holds it.
            self._settle_view()
            self._touching = self.brush.touch_and_look(
                tx, ty, tz, pitch, -1.0 if pitch >= 0 else 1.0, 0.0, dt, self.canvas, tracker
            )
        else:
            tracker.update(tx, ty)
        points = tracker.points
        n = len(points)
        index = tracker.index
        if reference is not None:
            last, settle = len(reference) - 1, self.settle_steps
            k = (steps if steps < last else last) - settle
            moving = last - settle
            self.progress = (0.0 if k < 0 else k / moving) if moving > 0 else 1.0
            done = steps >= last
        else:
            self.progress = max(self.progress, tracker.projected_progress(tx, ty))
            done = index >= n
        if failure is not None:
            self.failure = failure
            reward = FAILURE_REWARD[failure]
            terminated = True
        else:
            wx, wy = points[index if index < n else n - 1]  # tracker.target(), inline
            gx, gy = wx - tx, wy - ty
            reward = -math.sqrt(gx * gx + gy * gy)
            terminated = done
        truncated = not terminated and steps >= self.max_steps
        if terminated or truncated:
            self._ended = "terminated" if terminated else "truncated"
        if self.render_mode == "human":
            self.render()
        return (
            self._observation(),
            reward,
            terminated,
            truncated,
            self._info(done and tracker.n_reached == n),
        )

    def render(self) -> np.ndarray | None:
        if self.render_mode == "rgb_array":
            from acord_bench.scenarios.render import painting_image

            return painting_image(self.canvas.paint, self.template)
        return None

    def close(self) -> None:
        self._ended = "closed"
        if self._owns_world:
            self.world.close()
        elif self.world.holder is self:  # not once the world is lent on (a second close)
            # the borrowed world's line out of sight (parked for the next env on its shape)
            if not self.world.closed:
                put_away_template(self.world)
            self.world.release(self)

    # -- internals -----------------------------------------------------------------------
    def _settle_view(self) -> None:
        """Before the canvas changes: the last info's view cut now where anything holds it
        (:func:`.env_view.settle`)."""
        view = self._open_view
        if view is not None:
            self._open_view = None
            settle_view(view)

    def would_pass(self, index: int, tip_xy: np.ndarray, factor: float) -> bool:
        """Whether a tip at ``tip_xy``, outside the tolerance of waypoint ``index``, counts as
        past it under the pass rule with ``pass_radius_factor = factor`` (training with
        ``--strict-reach`` asks what the benchmark's rule would have done)."""
        return self.tracker.would_pass(index, tip_xy, factor)

    def upcoming_waypoints(self) -> np.ndarray:
        return self.tracker.upcoming(self.lookahead)

    def _observation(self) -> np.ndarray:
        return observation(self.world, self.tracker, self._previous, self.lookahead)

    def _info(self, success: bool = False) -> dict[str, Any]:
        # the view is cut where it is read (:mod:`.env_view`)
        if self.paint_enabled:
            tx, ty, _ = self.world._tip
            view = self._open_view = StepView(self.canvas, self.template, tx, ty)
        else:
            view = None
        return step_info(
            self.world, self.tracker, view, self._touching, self.progress, self.failure, success
        )


def _display_available() -> bool:
    """Whether a PyBullet GUI can open here (on Linux: DISPLAY or WAYLAND_DISPLAY is set)."""
    import os
    import sys

    return not sys.platform.startswith("linux") or bool(
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )
