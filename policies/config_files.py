"""Training configuration files: reading one (with ``--set``), its phases, the shipped ones,
and the configuration an older manifest's recorded switches stand for.

The schema is :mod:`acord_bench.policies.training_config`; ``docs/training.md`` is the
reference of every key.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from acord_bench import tomlfile
from acord_bench.errors import ConfigFileError, UnknownNameError
from acord_bench.policies.training_config import TrainingConfig

__all__ = [
    "CONFIG_DIR",
    "PhasePlan",
    "build_config",
    "config_path",
    "flat_recipe",
    "legacy_config",
    "load_config",
    "manifest_recipe",
    "parse_set",
    "resolve_phases",
    "shipped_config",
]

#: The shipped configurations, one per policy family (resolved: in an editable install the
#: module is a link to the source tree, where the files are).
CONFIG_DIR = Path(__file__).resolve().with_name("configs")


@dataclass(frozen=True)
class PhasePlan:
    """One phase of a run: train from ``from_step`` to ``to_step`` with ``config``."""

    from_step: int
    to_step: int
    config: TrainingConfig


def resolve_phases(
    config: TrainingConfig,
    style: str | None = None,
    source: str | Path = "config",
    steps: int | None = None,
) -> list[PhasePlan]:
    """The run's phases in order, each with its whole configuration and the step it trains
    to. ``style``: the style library's per-style plan; ``steps`` (``train --steps``): the
    run's total instead of the configuration's. A phase that starts at or past the total is
    left out, and one of no length is skipped."""
    total, starts = config.steps, [phase.from_step for phase in config.phases]
    if style is not None:
        plan = config.library_settings.per_style.get(style)
        if plan is not None:
            total = plan.steps or total
            starts = plan.phase_starts if plan.phase_starts is not None else starts
    steps = total if steps is None else int(steps)
    base = config.model_dump(mode="json", exclude={"phases"}, exclude_none=True)
    if base.get("library") is not None:
        base["library"]["per_style"] = {}  # the plans are of the whole run, not of a phase
    configs = [config.model_copy(update={"phases": []})]
    data = base
    for i, phase in enumerate(config.phases):
        data = _merge(data, phase.set)
        configs.append(tomlfile.validate(TrainingConfig, data, source, at=("phases", i, "set")))
    bounds = [0, *starts, steps]
    plans = []
    for i, phase_config in enumerate(configs):
        start, end = min(bounds[i], steps), min(max(bounds[i + 1], bounds[i]), steps)
        if end > start:
            plans.append(PhasePlan(start, end, phase_config.with_steps(end)))
    return plans


def _merge(base: Mapping[str, Any], update: Mapping[str, Any]) -> dict[str, Any]:
    """``update`` over ``base``: tables merge key by key, anything else is replaced."""
    out = copy.deepcopy(dict(base))
    for key, value in update.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def parse_set(item: str) -> tuple[list[str], Any]:
    """``key.sub=value`` -> (``["key", "sub"]``, value): the value read as a TOML value
    (``1e-4``, ``true``, ``[64, 64]``, ``"auto_0.1"``), or as text when it is none
    (``open``)."""
    key, sep, text = item.partition("=")
    path = [part.strip() for part in key.split(".")]
    if not sep or not all(path):
        raise ConfigFileError(
            f"--set {item}",
            None,
            "must be KEY=VALUE with a dotted KEY, e.g. sac.learning_rate=1e-4",
        )
    try:
        value = tomlfile.parse(f"value = {text.strip()}", "--set")["value"]
    except ConfigFileError:
        value = text.strip()
    return path, value


def _set(data: dict[str, Any], keys: Sequence[str], value: Any, source: str) -> None:
    """``data`` with the dotted ``keys`` set to ``value`` (in place; tables made as needed)."""
    node = data
    for key in keys[:-1]:
        child = node.setdefault(key, {})
        if not isinstance(child, dict):
            raise ConfigFileError(source, ".".join(keys), f"{key!r} is not a table")
        node = child
    node[keys[-1]] = value


def build_config(
    learner: str, settings: Mapping[str, Any] | None = None, *, steps: int = 20_000, seed: int = 0
) -> TrainingConfig:
    """A configuration from its defaults and dotted ``settings`` (``{"task.protocol": "open",
    "shaping": [{"kind": "workspace_guard"}]}``), validated as a file would be."""
    data: dict[str, Any] = {"learner": learner, "steps": steps, "seed": seed}
    for key, value in (settings or {}).items():
        _set(data, key.split("."), copy.deepcopy(value), "settings")
    config = tomlfile.validate(TrainingConfig, data, "settings")
    resolve_phases(config, source="settings")
    return config


def load_config(path: str | Path, sets: Sequence[str] = ()) -> TrainingConfig:
    """Read and validate a configuration file, then apply each ``--set`` in order (each
    validated as it is applied, so an error names the ``--set`` that caused it); every phase
    is validated too."""
    source = str(path)
    data = tomlfile.parse(
        tomlfile.read_toml_text(Path(path), what="training configuration"), source
    )
    config = tomlfile.validate(TrainingConfig, data, source)
    for item in sets:
        keys, value = parse_set(item)
        data = copy.deepcopy(data)
        _set(data, keys, value, f"--set {item}")
        config = tomlfile.validate(TrainingConfig, data, f"--set {item}")
    resolve_phases(config, source=source)
    return config


def config_path(name: str) -> Path:
    """A shipped configuration's file (``acord-paper``, ``library-open``, ...)."""
    return CONFIG_DIR / f"{name}.toml"


def shipped_config(name: str) -> TrainingConfig:
    """A shipped configuration, read and validated."""
    known = sorted(p.stem for p in CONFIG_DIR.glob("*.toml"))
    if name not in known:
        raise UnknownNameError("training configuration", name, known)
    return load_config(config_path(name))


#: Switches older manifests may record that no configuration has any more (one-offs no
#: shipped policy used), with the value that meant "off".
RETIRED_SWITCHES = {
    "progress_threshold": None,
    "max_speed": None,
    "reach_margin": 0.0,
    "offset_penalty": 0.0,
}


def legacy_config(
    options: Mapping[str, Any], learner: str, steps: int = 1, seed: int = 0
) -> dict[str, Any]:
    """The configuration (as data) that an older manifest's ``extra["training_options"]``
    (the switches of ``train`` before configuration files) stands for; a switch it does not
    record was at its default. Validate it with :class:`TrainingConfig` for the typed form;
    retired switches (:data:`RETIRED_SWITCHES`) that were on are under ``"retired"``."""
    o = dict(options)
    protocol = o.get("protocol", "paper")
    opened = protocol != "paper"
    shaping: list[dict[str, Any]] = []
    if o.get("path_end_truncates"):
        shaping.append({"kind": "path_end_is_time_limit"})
    if o.get("workspace_guard"):
        shaping.append({"kind": "workspace_guard"})
    if o.get("miss_penalty"):
        shaping.append({"kind": "miss_penalty", "penalty": float(o["miss_penalty"])})
    if o.get("lateral_penalty"):
        shaping.append({"kind": "lateral_penalty", "weight": float(o["lateral_penalty"])})
    smooth = "style"
    if opened and o.get("xy_only_smoothing"):
        smooth = "xy"
    elif opened and o.get("smooth_xy"):
        smooth = "all"
    reward: dict[str, Any] = {
        "failure_scale": float(o.get("failure_scale", 1.0)),
        "paint_progress": bool(o.get("paint_progress", False)),
        "smoothness": float(o.get("smoothness", 0.0)),
        "smooth_axes": smooth,
        "hold_penalty": float(o.get("hold_penalty", 0.0)),
    }
    if o.get("heading_cos") is not None:
        reward["heading_cos"] = float(o["heading_cos"])
    head: dict[str, Any] = {
        "observation": o.get("observation", "full"),
        "action_frame": o.get("action_frame", "world"),
        "action_filter": float(o.get("action_filter", 0.0)),
        "filter_axes": "xy" if o.get("xy_only_smoothing") and o.get("action_filter") else "all",
        "action_repeat": int(o.get("action_repeat", 1)),
        "corner_hold": bool(o.get("corner_hold", False)),
        "corner_turns": o.get("corner_turns", "tip"),
        "settle_first": bool(o.get("settle_first", False)),
    }
    if o.get("speed_cap") is not None:
        head["speed_cap"] = float(o["speed_cap"])
    data: dict[str, Any] = {
        "learner": learner,
        "steps": steps,
        "seed": seed,
        "task": {"protocol": protocol, "strict_reach": bool(o.get("strict_reach", False))},
        "reward": reward,
        "shaping": shaping,
        "sac": {"ent_coef": o.get("ent_coef") or "auto"},
        "head": head,
    }
    if learner == "acord":
        data["acord"] = {
            "anchor_weight": float(o.get("anchor_weight", 1.0)),
            "min_slope": float(o.get("min_slope", 0.0)),
            "soft_clip": bool(o.get("soft_clip", True)),
            "press_anchor": bool(o.get("press_anchor", True)),
            "temporal_smoothness": float(o.get("temporal_smoothness", 0.0)),
        }
    retired = {
        key: o[key] for key, off in RETIRED_SWITCHES.items() if o.get(key, off) not in (off, None)
    }
    if retired:
        data["retired"] = retired
    return data


def manifest_recipe(manifest: Mapping[str, Any]) -> dict[str, Any] | None:
    """What a policy manifest says it was trained with, as a configuration's recipe
    (:meth:`TrainingConfig.recipe`): its resolved configuration, or for an older manifest the
    configuration its recorded switches stand for; ``None`` when it records neither."""
    extra = manifest.get("extra", {}) or {}
    config = extra.get("config")
    if isinstance(config, Mapping):
        return {
            key: copy.deepcopy(config[key])
            for key in ("task", "reward", "shaping", "sac", "head", "acord")
            if key in config
        }
    options = extra.get("training_options")
    if not isinstance(options, Mapping):
        return None
    learner = "acord" if manifest.get("algorithm") == "acord-sac" else "library"
    data = legacy_config(options, learner)
    recipe = tomlfile.validate(
        TrainingConfig,
        {k: v for k, v in data.items() if k != "retired"},
        "the manifest's training_options",
    ).recipe()
    if "retired" in data:
        recipe["retired"] = data["retired"]
    return recipe


def flat_recipe(recipe: Mapping[str, Any]) -> dict[str, Any]:
    """A recipe as dotted keys (``reward.smoothness``; a shaping step as
    ``shaping.<kind>.<parameter>``, or ``shaping.<kind>: true`` when it has none), the form
    the ablation page diffs."""
    out: dict[str, Any] = {}
    for section, value in recipe.items():
        if section == "shaping":
            for step in value:
                params = {k: v for k, v in step.items() if k != "kind" and v is not None}
                if not params:
                    out[f"shaping.{step['kind']}"] = True
                for key, item in params.items():
                    out[f"shaping.{step['kind']}.{key}"] = item
        elif isinstance(value, Mapping):
            for key, item in value.items():
                out[f"{section}.{key}"] = item
        else:
            out[section] = value
    return out
