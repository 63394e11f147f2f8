"""The one episode loop: scenario x controller x simulated user x seed -> scored result.

Every command (trace aside, which needs no user), the sweep and the tests run episodes through
:func:`run_episode`. A controller that raises, returns NaN or the wrong shape ends its
episode as a failure with the reason; the painting so far is still scored and returned.
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.scoring import best_alignment, coverage

#: Seed streams so the env, the user and the controller draw independent random numbers.
_ENV_STREAM, _USER_STREAM, _CONTROLLER_STREAM = 0, 1, 2


def derive_seed(seed: int, stream: int) -> int:
    return int(np.random.SeedSequence([seed, stream]).generate_state(1)[0])


@dataclass
class EpisodeResult:
    """Scores, per-step trace and painting of one episode."""

    controller: str
    scenario: str
    user: str
    seed: int
    scores: dict[str, Any]
    trace: dict[str, np.ndarray] = field(repr=False)
    paint: np.ndarray = field(repr=False)
    template: np.ndarray = field(repr=False)
    config: dict[str, Any] = field(default_factory=dict)

    def save(self, out: str | Path) -> Path:
        """Write ``painting.png``, ``style.png``, ``scores.json``, ``trace.csv`` and
        ``paint.npz`` to ``out``."""
        from acord_bench.reports.plots import plot_episode
        from acord_bench.scenarios.render import painting_image, save_png

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        save_png(painting_image(self.paint, self.template), out / "painting.png")
        record = {"controller": self.controller, "scenario": self.scenario, "user": self.user,
                  "seed": self.seed, **self.scores, "config": self.config}
        (out / "scores.json").write_text(json.dumps(record, indent=2) + "\n")
        write_trace_csv(self.trace, out / "trace.csv")
        np.savez_compressed(out / "paint.npz", paint=self.paint, template=self.template)
        if len(self.trace["t"]):
            plot_episode(self, out / "style.png")
        return out


def write_trace_csv(trace: dict[str, np.ndarray], path: Path) -> None:
    columns: list[tuple[str, np.ndarray]] = []
    for name, values in trace.items():
        values = np.asarray(values)
        if values.ndim == 1:
            columns.append((name, values))
        else:
            columns.extend((f"{name}_{j}", values[:, j]) for j in range(values.shape[1]))
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow([c for c, _ in columns])
        for row in zip(*(v for _, v in columns)):
            writer.writerow([f"{x:.6g}" if isinstance(x, (float, np.floating)) else x
                             for x in row])


def _check_action(action: Any) -> tuple[np.ndarray | None, str | None]:
    try:
        arr = np.asarray(action, dtype=float)
    except (TypeError, ValueError):
        return None, f"controller_error: action is not numeric ({type(action).__name__})"
    if arr.shape != (4,):
        return None, f"controller_error: action has shape {arr.shape}, expected (4,)"
    if not np.all(np.isfinite(arr)):
        return None, f"controller_error: action is not finite ({arr.tolist()})"
    return arr, None


def run_episode(controller: Any, scenario: Any = "heart", user: Any = "steady", seed: int = 0,
                *, env_kwargs: dict[str, Any] | None = None,
                controller_kwargs: dict[str, Any] | None = None) -> EpisodeResult:
    """Run one episode and score it.

    ``controller``: a registered name, ``module:Class`` or a :class:`Controller` instance.
    ``scenario``: a name, a path or a :class:`Scenario`. ``user``: a name, a path or a
    ``UserSpec``.
    """
    from acord_bench.controllers.base import Controller, InputKind, TaskInfo
    from acord_bench.controllers.registry import make_controller
    from acord_bench.scenarios.env import PaintingEnv
    from acord_bench.scenarios.styles import load_styles
    from acord_bench.scenarios.users import load_user, make_user

    styles = load_styles()
    if isinstance(controller, Controller):
        ctrl = controller
        controller_name = ctrl.name or type(controller).__name__
    else:
        ctrl = make_controller(str(controller), **(controller_kwargs or {}))
        controller_name = str(controller)
    user_spec = user if not isinstance(user, (str, Path)) else load_user(str(user))
    sim_user = make_user(user_spec, styles)

    env = PaintingEnv(scenario, **(env_kwargs or {}))
    started = time.perf_counter()
    try:
        obs, info = env.reset(seed=derive_seed(seed, _ENV_STREAM))
        task = TaskInfo.from_env(env)
        kind = InputKind(ctrl.input_kind)
        sim_user.reset(derive_seed(seed, _USER_STREAM), kind, env.control_dt)
        choice = sim_user.choose(ctrl.menu()) if kind is InputKind.MENU else None
        failure: str | None = None
        try:
            ctrl.reset(task, derive_seed(seed, _CONTROLLER_STREAM), choice)
        except Exception as exc:  # a plug-in's bug ends its episode, not the sweep
            failure = f"controller_error: reset raised {type(exc).__name__}: {exc}"

        rows: dict[str, list[Any]] = {k: [] for k in (
            "t", "tip_x", "tip_y", "press", "pitch", "intended_press", "intended_pitch",
            "input", "action", "reward", "in_contact", "waypoint_index")}
        diagnostics: dict[str, list[Any]] = {}
        effort = 0.0
        terminated = truncated = False
        success = False
        step = 0
        while failure is None and not (terminated or truncated):
            t = step * env.control_dt
            achieved = np.array([info["press"], info["pitch"]])
            intended = sim_user.intended(t)
            user_input = sim_user.act(t, achieved)
            try:
                raw_action = ctrl.act(obs, user_input)
            except Exception as exc:
                failure = f"controller_error: act raised {type(exc).__name__}: {exc}"
                break
            action, failure = _check_action(raw_action)
            if action is None:
                break
            obs, reward, terminated, truncated, info = env.step(action)
            effort = float(sim_user.effort)
            rows["t"].append(t)
            rows["tip_x"].append(info["tip_xy"][0])
            rows["tip_y"].append(info["tip_xy"][1])
            rows["press"].append(info["press"])
            rows["pitch"].append(info["pitch"])
            rows["intended_press"].append(intended[0])
            rows["intended_pitch"].append(intended[1])
            rows["input"].append(np.full(2, np.nan) if user_input is None
                                 else np.asarray(user_input, dtype=float).reshape(2))
            rows["action"].append(action)
            rows["reward"].append(reward)
            rows["in_contact"].append(info["in_contact"])
            rows["waypoint_index"].append(info["waypoint_index"])
            for key, value in ctrl.diagnostics().items():
                diagnostics.setdefault(key, []).append(value)
            for key, value in sim_user.diagnostics().items():
                diagnostics.setdefault(key, []).append(value)
            success = bool(info["success"])
            failure = info["failure"]
            step += 1
        if failure is None and not success:
            failure = "timeout"
        wall = time.perf_counter() - started
        trace = {k: np.asarray(v) for k, v in rows.items()}
        for key, values in diagnostics.items():
            trace[key] = np.asarray(values, dtype=float)
        scores = _score(env, trace, styles, success, failure, step, wall, effort)
        config = {
            "controller_version": getattr(ctrl, "version", "1"),
            "controller_kwargs": controller_kwargs or {},
            "env_kwargs": env_kwargs or {},
            "input_kind": kind.value,
            "menu_choice": choice,
            "user_spec": getattr(user_spec, "name", str(user)),
        }
        return EpisodeResult(controller_name, env.scenario.name,
                             getattr(user_spec, "name", str(user)), seed, scores, trace,
                             env.canvas.paint.copy(), env.template.copy(), config)
    finally:
        env.close()


def _score(env: Any, trace: dict[str, np.ndarray], styles: Any, success: bool,
           failure: str | None, steps: int, wall: float, effort: float) -> dict[str, Any]:
    alignment = best_alignment(env.canvas.paint, env.template, resolution=env.canvas.resolution)
    scores: dict[str, Any] = {
        "coverage": coverage(env.canvas.paint, env.template),
        "consistency": alignment.consistency,
        "success": success,
        "failure": failure,
        "steps": steps,
        "time_s": steps * env.control_dt,
        "wall_time_s": wall,
        "alignment_shift_mm": [1000 * s for s in alignment.shift_m],
        "alignment_angle_deg": alignment.angle_deg,
        "effort": effort,
    }
    if steps == 0:
        scores.update(intent_error=math.nan, style_range=0.0, style_range_press=0.0,
                      style_range_pitch=0.0)
        return scores
    achieved = styles.normalise(np.stack([trace["press"], trace["pitch"]], axis=1))
    intended = styles.normalise(np.stack([trace["intended_press"], trace["intended_pitch"]], 1))
    # Error in normalised style units (each axis's range = 1), averaged over both axes.
    scores["intent_error"] = float(np.mean(np.abs(achieved - intended)))
    painting = trace["in_contact"].astype(bool)
    span = np.zeros(2)
    if painting.any():
        # 5th to 95th percentile: the styles the painting holds, not the touch-down transient.
        lo, hi = np.percentile(achieved[painting], [5, 95], axis=0)
        span = hi - lo
    scores["style_range_press"], scores["style_range_pitch"] = float(span[0]), float(span[1])
    scores["style_range"] = float(span.mean())
    return scores
