"""A painting training run as data: the TOML configuration ``acord-bench train --config`` reads.

One file per policy family ships in ``policies/configs/`` (``acord-paper``, ``acord-open``,
``library-paper``, ``library-open``); training any shipped policy again is ``train acord|library
--config`` of its file. A file is validated by the project's one TOML reader
(:mod:`acord_bench.tomlfile`: strict types, no unknown keys, errors naming the file and the
dotted field) into typed sections:

* ``learner``, ``steps``, ``seed``: which learner, how many env steps in all, the seed;
* ``[task]``: the protocol and training's waypoint rule;
* ``[reward]``: Eq. 2's terms and the penalties priced every step
  (:mod:`acord_bench.policies.painting_reward`);
* ``[[shaping]]``: the training-only wrappers, in order from the env out (the workspace
  guard, the path end as a time limit, the miss and lateral penalties);
* ``[sac]``: SAC's settings;
* ``[head]``: the policy head (:class:`~acord_bench.policies.head.PolicyHead`), which the
  manifest records and the controllers serve;
* ``[acord]`` (ACORD only): the discriminators' anchor, slope floor, feature clip;
* ``[library]`` (the style library only): the styles, the final evaluation's shapes, and
  per-style steps and phase starts;
* ``[[phases]]``: fine-tuning phases, each ``from_step`` and a partial configuration ``set``
  merged over the one before.

Reading a file, ``--set key=value`` (one dotted key, ``--set sac.learning_rate=1e-4``,
validated the same way) and the phases are :mod:`acord_bench.policies.config_files`. The
manifest stores the resolved configuration (:meth:`TrainingConfig.resolved`).
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, Strict, field_validator, model_validator

from acord_bench import tomlfile
from acord_bench.errors import AcordBenchError
from acord_bench.policies.head import LOOKAHEAD, MAX_ACTION_REPEAT, PolicyHead, observation_scale
from acord_bench.tomlfile import Between, FileModel, Name, Positive, PositiveInt, fail

__all__ = [
    "MAX_TRAINING_SEED",
    "MIN_PROGRESS_SPEED",
    "PAPER_MIN_PRESS",
    "SHAPING_KINDS",
    "Phase",
    "TrainingConfig",
]

#: Under ``open``, h > 0 needs this share of full speed toward the next waypoint.
MIN_PROGRESS_SPEED = 0.3
#: Under ``paper`` the env moves x-y, so "progress" is painting: ``h = press - 0.25 mm``.
PAPER_MIN_PRESS = 0.00025


def _non_negative(value: float) -> float:
    if value < 0:
        raise fail(f"must be 0 or more, got {value!r}")
    return value


def _whole_non_negative(value: int) -> int:
    if value < 0:
        raise fail(f"must be a whole number, 0 or more, got {value!r}")
    return value


#: The largest training seed: numpy's and torch's generators take seeds below 2**32.
MAX_TRAINING_SEED = 2**32 - 1


def _training_seed(value: int) -> int:
    if not 0 <= value <= MAX_TRAINING_SEED:
        raise fail(f"must be a whole number from 0 to {MAX_TRAINING_SEED}, got {value!r}")
    return value


NonNegative = Annotated[float, Strict(), AfterValidator(_non_negative)]
Whole = Annotated[int, Strict(), AfterValidator(_whole_non_negative)]
TrainingSeed = Annotated[int, Strict(), AfterValidator(_training_seed)]


class TaskSection(FileModel):
    """What is trained on: the protocol (``paper``: the env moves x-y, the policy press and
    pitch; ``open``: the policy commands all four axes; or a protocol file's path) and, under
    ``open``, ``strict_reach`` (training's next waypoint moves on only when the tip reaches it
    within the tolerance, never when it passes nearby)."""

    protocol: Name = "paper"
    strict_reach: bool = False


class RewardSection(FileModel):
    """Eq. 2's terms and the penalties every step is priced with
    (:mod:`acord_bench.policies.painting_reward`).

    ``failure_scale`` multiplies the scene's failure rewards; under ``open``,
    ``paint_progress`` (h also needs the brush to paint) and ``heading_cos`` (h also needs the
    command within ``arccos`` of it of the way to the next waypoint); ``smoothness``: the
    action-rate penalty's weight, over ``smooth_axes`` (``style``: height and pitch rate;
    ``xy``: the x-y entries, ``open`` only; ``all``); ``hold_penalty`` (the style library):
    the price of a style beyond half the hold band."""

    failure_scale: Positive = 1.0
    paint_progress: bool = False
    heading_cos: Annotated[float, Strict(), AfterValidator(lambda v: _open_interval(v))] | None = (
        None
    )
    smoothness: NonNegative = 0.0
    smooth_axes: Literal["style", "xy", "all"] = "style"
    hold_penalty: NonNegative = 0.0


def _open_interval(value: float) -> float:
    if not -1.0 < value < 1.0:
        raise fail(f"must be between -1 and 1 (exclusive), got {value!r}")
    return value


#: The ``[[shaping]]`` kinds: what each does and its parameters' defaults (``None``: required).
SHAPING_KINDS: dict[str, dict[str, float | None]] = {
    # A command past the workspace limits is clipped and costs `penalty` instead of ending
    # the episode (evaluations are never guarded).
    "workspace_guard": {"penalty": 5.0},
    # `paper` only: the path's end truncates the episode (SAC bootstraps through it).
    "path_end_is_time_limit": {},
    # `open` only: each waypoint passed without being reached costs `penalty` (with
    # task.strict_reach: each the benchmark's rule would have passed unreached, once).
    "miss_penalty": {"penalty": 50.0},
    # `open` only: each step costs `weight` times the applied x-y command's speed across the
    # line to the next waypoint (a share of full speed).
    "lateral_penalty": {"weight": None},
}


class ShapingStep(FileModel):
    """One ``[[shaping]]`` entry: its ``kind`` (:data:`SHAPING_KINDS`) and that kind's
    parameters (``penalty`` or ``weight``), each a positive number."""

    kind: Literal["workspace_guard", "path_end_is_time_limit", "miss_penalty", "lateral_penalty"]
    penalty: Positive | None = None
    weight: Positive | None = None

    @classmethod
    def allowed_entries(cls, data: dict[str, Any]) -> list[str]:
        return ["kind", *SHAPING_KINDS.get(str(data.get("kind")), {})]

    @model_validator(mode="before")
    @classmethod
    def _kind_first(cls, data: Any) -> Any:
        if isinstance(data, dict):
            kind = data.get("kind")
            if kind not in SHAPING_KINDS:
                raise fail(
                    "missing (it is required): one of " + ", ".join(SHAPING_KINDS)
                    if kind is None
                    else tomlfile.unknown_problem("shaping kind", str(kind), list(SHAPING_KINDS)),
                    "kind",
                )
            for key, default in SHAPING_KINDS[kind].items():
                if key not in data:
                    if default is None:
                        raise fail(f"missing (it is required by {kind!r})", key)
                    data = {**data, key: default}
        return data

    def params(self) -> dict[str, float]:
        """This kind's parameters."""
        return {key: getattr(self, key) for key in SHAPING_KINDS[self.kind]}


class SacSection(FileModel):
    """SAC's settings (SB3's names; ``ent_coef`` in SB3's syntax: ``auto``, ``auto_0.1``
    (tuned, from 0.1) or a fixed number as text)."""

    ent_coef: Name = "auto"
    learning_rate: Positive = 3e-4
    batch_size: PositiveInt = 256
    gamma: Annotated[float, Between(0.0, 1.0)] = 0.99
    tau: Annotated[float, Between(0.0, 1.0)] = 0.02
    buffer_size: PositiveInt = 300_000
    learning_starts: Whole = 2_000
    net_arch: list[PositiveInt] = [128, 128]

    @field_validator("ent_coef")
    @classmethod
    def _entropy(cls, value: str) -> str:
        if value != "auto":
            try:
                number = float(value.removeprefix("auto_"))
            except ValueError:
                number = math.nan
            if not (math.isfinite(number) and number > 0):
                raise fail(
                    f"must be auto, auto_X (tuned, from X) or X (fixed), X a number "
                    f"above 0, got {value!r}"
                )
        return value

    def kwargs(self) -> dict[str, Any]:
        """SB3's ``SAC`` keyword arguments."""
        out = self.model_dump()
        out["policy_kwargs"] = {"net_arch": list(out.pop("net_arch"))}
        return out


class HeadSection(FileModel):
    """The policy head (:class:`~acord_bench.policies.head.PolicyHead`): part of the policy,
    recorded in its manifest and applied by the controllers.

    ``observation``: ``full`` or, under ``paper``, ``style`` (tip height and pitch only);
    under ``open``: ``action_frame`` (``world`` or ``waypoint``: along and across the line to
    the next waypoint), ``speed_cap`` (a share of full speed), ``corner_hold``,
    ``corner_turns`` (``tip`` or ``path``) and ``settle_first`` (the scripted tracer's rules);
    ``action_filter`` (a low-pass filter's beta, 0: none) over ``filter_axes`` (``all`` or
    ``xy``); ``action_repeat`` (control steps each decision is held)."""

    observation: Literal["full", "style"] = "full"
    action_frame: Literal["world", "waypoint"] = "world"
    speed_cap: Annotated[float, Strict(), AfterValidator(lambda v: _cap(v))] | None = None
    action_filter: Annotated[float, Strict(), AfterValidator(lambda v: _beta(v))] = 0.0
    filter_axes: Literal["all", "xy"] = "all"
    action_repeat: Annotated[int, Strict(), AfterValidator(lambda v: _repeat(v))] = 1
    corner_hold: bool = False
    corner_turns: Literal["tip", "path"] = "tip"
    settle_first: bool = False


def _cap(value: float) -> float:
    if not MIN_PROGRESS_SPEED < value <= 1.0:
        raise fail(
            f"must lie above the progress threshold ({MIN_PROGRESS_SPEED:g}) and at "
            f"most 1, got {value!r}"
        )
    return value


def _beta(value: float) -> float:
    if not 0.0 <= value < 1.0:
        raise fail(f"must be in [0, 1), got {value!r}")
    return value


def _repeat(value: int) -> int:
    if not 1 <= value <= MAX_ACTION_REPEAT:
        raise fail(f"must be a whole number in 1..{MAX_ACTION_REPEAT}, got {value!r}")
    return value


class AcordSection(FileModel):
    """ACORD's discriminators: the anchor term's weight (0: Eq. 1 alone), the slope floor
    (0: off), the features' soft clip, and k1 = 0 at the lightest touch that paints
    (``press_anchor``) rather than the axis's 0 mm; ``temporal_smoothness``: CAPS's temporal
    term on the actor's loss (0: off)."""

    anchor_weight: NonNegative = 1.0
    min_slope: Annotated[float, Between(0.0, 1.0)] = 0.0
    soft_clip: bool = True
    press_anchor: bool = True
    temporal_smoothness: NonNegative = 0.0


class StylePlan(FileModel):
    """One style's own budget: its ``steps`` and each phase's start (``phase_starts``, one per
    ``[[phases]]`` entry)."""

    steps: PositiveInt | None = None
    phase_starts: list[Whole] | None = None


class LibrarySection(FileModel):
    """The style library: which ``styles`` (default all six), the shapes of the final
    evaluation the ship gate reads (``eval_episodes``), and per-style plans."""

    styles: list[Name] | None = None
    eval_episodes: PositiveInt = 4
    per_style: dict[str, StylePlan] = {}


class Phase(FileModel):
    """From ``from_step`` on, the configuration with ``set`` (a partial configuration of
    ``reward``, ``shaping``, ``sac``, ``head``, ``acord``) merged over the phase before."""

    from_step: PositiveInt
    set: dict[str, Any]

    @field_validator("set")
    @classmethod
    def _sections(cls, value: dict[str, Any]) -> dict[str, Any]:
        allowed = ["reward", "shaping", "sac", "head", "acord"]
        for key in value:
            if key not in allowed:
                raise fail(
                    tomlfile.unknown_problem("section a phase may change", key, allowed), key
                )
        return value


class TrainingConfig(FileModel):
    """A whole training configuration (see the module's doc)."""

    entry = "table"

    learner: Literal["acord", "library"]
    description: str = ""
    steps: PositiveInt
    seed: TrainingSeed = 0
    task: TaskSection = TaskSection()
    reward: RewardSection = RewardSection()
    shaping: list[ShapingStep] = []
    sac: SacSection = SacSection()
    head: HeadSection = HeadSection()
    acord: AcordSection | None = None
    library: LibrarySection | None = None
    phases: list[Phase] = []

    @model_validator(mode="after")
    def _together(self) -> TrainingConfig:
        from acord_bench.protocol import load_protocol

        try:
            xy = load_protocol(self.task.protocol).xy
        except AcordBenchError as error:
            raise fail(str(error), "task", "protocol") from None
        opened = xy == "controller"
        kinds = [step.kind for step in self.shaping]
        for kind in set(kinds):
            if kinds.count(kind) > 1:
                raise fail(f"{kind!r} is given {kinds.count(kind)} times; give it once", "shaping")
        needs_open: dict[tuple[str | int, ...], bool] = {
            ("task", "strict_reach"): self.task.strict_reach,
            ("reward", "paint_progress"): self.reward.paint_progress,
            ("reward", "heading_cos"): self.reward.heading_cos is not None,
            ("reward", "smooth_axes"): self.reward.smooth_axes != "style",
            ("head", "action_frame"): self.head.action_frame != "world",
            ("head", "speed_cap"): self.head.speed_cap is not None,
            ("head", "filter_axes"): self.head.filter_axes != "all",
            ("head", "corner_hold"): self.head.corner_hold,
            ("head", "settle_first"): self.head.settle_first,
        }
        for i, kind in enumerate(kinds):
            needs_open[("shaping", i, "kind")] = kind in ("miss_penalty", "lateral_penalty")
        for at, used in needs_open.items():
            if used and not opened:
                raise fail(
                    f"needs a protocol whose controller moves x-y (open), not "
                    f"{self.task.protocol!r}",
                    *at,
                )
        if opened and self.head.observation != "full":
            raise fail(
                "leaves out the waypoints: it needs a protocol whose env moves x-y "
                f"(paper), not {self.task.protocol!r}",
                "head",
                "observation",
            )
        if opened and "path_end_is_time_limit" in kinds:
            raise fail(
                "needs a protocol whose env moves x-y (paper): there the controller "
                "decides when the path ends",
                "shaping",
                kinds.index("path_end_is_time_limit"),
                "kind",
            )
        if self.head.corner_turns != "tip" and not self.head.corner_hold:
            raise fail(
                "says how corner_hold tells a corner: set head.corner_hold too",
                "head",
                "corner_turns",
            )
        if self.head.filter_axes != "all" and not self.head.action_filter:
            raise fail(
                "says which axes the filter covers: set head.action_filter too",
                "head",
                "filter_axes",
            )
        if self.learner == "acord":
            if self.library is not None:
                raise fail('is for the style library (learner = "library")', "library")
            if self.head.observation != "full":
                raise fail(
                    "the ACORD controller feeds its policy the full observation",
                    "head",
                    "observation",
                )
            if self.reward.hold_penalty:
                raise fail(
                    "is a style-library term: ACORD holds no fixed style", "reward", "hold_penalty"
                )
        else:
            if self.acord is not None:
                raise fail('is for ACORD (learner = "acord")', "acord")
            self._check_library()
        starts = [phase.from_step for phase in self.phases]
        if starts != sorted(set(starts)):
            raise fail(f"phases must start at increasing steps, got {starts}", "phases")
        return self

    def _check_library(self) -> None:
        from acord_bench.scenarios.styles import load_styles

        names = load_styles().names()
        library = self.library or LibrarySection()
        for i, name in enumerate(library.styles or []):
            if name not in names:
                raise fail(tomlfile.unknown_problem("style", name, names), "library", "styles", i)
        for name, plan in library.per_style.items():
            if name not in names:
                raise fail(
                    tomlfile.unknown_problem("style", name, names), "library", "per_style", name
                )
            if plan.phase_starts is not None and len(plan.phase_starts) != len(self.phases):
                raise fail(
                    f"gives {len(plan.phase_starts)} phase starts for {len(self.phases)} phases",
                    "library",
                    "per_style",
                    name,
                    "phase_starts",
                )

    # -- derived ---------------------------------------------------------------------------

    @property
    def controls_xy(self) -> bool:
        from acord_bench.protocol import load_protocol

        return load_protocol(self.task.protocol).xy == "controller"

    @property
    def acord_settings(self) -> AcordSection:
        return self.acord or AcordSection()

    @property
    def library_settings(self) -> LibrarySection:
        return self.library or LibrarySection()

    @property
    def smooth_axes(self) -> tuple[int, ...]:
        """The policy-output entries the action-rate penalty covers (under ``paper`` the
        output is the two style rates)."""
        if not self.controls_xy:
            return (0, 1)
        return {"style": (2, 3), "xy": (0, 1), "all": (0, 1, 2, 3)}[self.reward.smooth_axes]

    def shaping_step(self, kind: str) -> Any:
        """The ``[[shaping]]`` entry of that kind, or ``None``."""
        return next((step for step in self.shaping if step.kind == kind), None)

    def policy_head(self) -> PolicyHead:
        """The :class:`PolicyHead` this configuration trains (and the manifest records)."""
        from acord_bench.scenarios.env import observation_layout

        head = self.head
        entries = None
        if head.observation == "style":
            layout = observation_layout(LOOKAHEAD)
            entries = (layout["tip_position"].start + 2, layout["pitch"].start)
        return PolicyHead(
            observation_scale=tuple(float(s) for s in observation_scale()),
            observation_entries=entries,
            action_dim=4 if self.controls_xy else 2,
            action_frame=head.action_frame,
            speed_cap=head.speed_cap,
            action_filter=head.action_filter,
            filter_axes=(0, 1) if head.filter_axes == "xy" else None,
            action_repeat=head.action_repeat,
            corner_hold=head.corner_hold,
            settle_first=head.settle_first,
            corner_turns=head.corner_turns,
        )

    def _sections(self, exclude_none: bool) -> dict[str, Any]:
        data = self.model_dump(mode="json", exclude_none=exclude_none)
        # The learner's own section, at its defaults where the file leaves it out.
        if self.learner == "acord":
            data["acord"] = self.acord_settings.model_dump(mode="json")
        else:
            data["library"] = self.library_settings.model_dump(
                mode="json", exclude_none=exclude_none
            )
        return data

    def recipe(self) -> dict[str, Any]:
        """The sections that shape what is learnt (a resume compares them across phases)."""
        data = self._sections(exclude_none=False)
        return {
            key: data[key]
            for key in ("task", "reward", "shaping", "sac", "head", "acord")
            if key in data
        }

    def resolved(self) -> dict[str, Any]:
        """The whole configuration, every default filled in (what the manifest stores; it
        validates as a :class:`TrainingConfig` again)."""
        return self._sections(exclude_none=True)

    def with_steps(self, steps: int) -> TrainingConfig:
        return self.model_copy(update={"steps": int(steps)})
