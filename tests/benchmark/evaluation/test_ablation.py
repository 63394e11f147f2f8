"""The ACORD ablation page (``acord-bench ablation-report``) on tiny trainings."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from acord_bench.evaluation.ablation import summarise, write_ablation_report
from acord_bench.evaluation.ablation_report import addition_effects
from acord_bench.policies.config_files import build_config
from acord_bench.policies.painting_acord import train_painting_acord
from acord_bench.policies.training_config import TrainingConfig

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _tiny_run(out: Path, config: TrainingConfig, sac: dict, evaluation: dict) -> Path:
    train_painting_acord(
        config,
        out,
        progress_bar=False,
        sac_kwargs=sac,
        eval_kwargs=evaluation,
        discriminator_kwargs={"hidden_sizes": (8, 8)},
    )
    return out


def _config(settings: dict) -> TrainingConfig:
    return build_config("acord", settings, steps=200, seed=3)


def _in(value: float | None, lo: float, hi: float) -> bool:
    return value is not None and not math.isnan(value) and lo <= value <= hi


def test_ablation_report_has_one_row_per_run_with_numbers_in_range(
    tmp_path: Path, tiny_sac: dict, tiny_eval: dict
) -> None:
    plain = _config(
        {"acord.anchor_weight": 0.0, "acord.soft_clip": False, "reward.smoothness": 0.3}
    )
    runs = [
        _tiny_run(tmp_path / "plain", plain, tiny_sac, tiny_eval),
        _tiny_run(tmp_path / "both", _config({"reward.smoothness": 0.3}), tiny_sac, tiny_eval),
    ]
    out = tmp_path / "results" / "abl.md"
    write_ablation_report(runs, out, episodes=1, levels=2, others=(0.5, 1.0), command="cmd")
    figures = json.loads(
        (tmp_path / "results" / "abl" / "figures.json").read_text(encoding="utf-8")
    )
    rows = figures["rows"]
    assert [r["name"] for r in rows] == ["plain", "both"]
    assert [(r["acord.anchor_weight"], r["acord.soft_clip"]) for r in rows] == [
        (0.0, False),
        (1.0, True),
    ]
    for r in rows:
        assert r["steps"] == 200 and r["episodes"] == 2  # one per shape
        assert _in(r["wall_time_s"], 0.0, 600.0) and r["steps_per_s"] > 0
        assert _in(r["completion"], 0.0, 1.0)
        for feature in ("press", "pitch"):
            assert _in(r[f"{feature}_on_axis"], 0.0, 1.0)
            # rho is nan for a flat map (an untrained policy may hold one feature constant).
            rho = r[f"{feature}_rho"]
            assert rho is None or math.isnan(rho) or -1.0 <= rho <= 1.0
        assert r["t90_missing"] >= 0 and (
            r["t90_worst_s"] is None or r["t90_worst_s"] >= r["t90_median_s"] > 0
        )
        assert r["style_action_rate"] is None or 0.0 <= r["style_action_rate"] <= 2.0
    text = out.read_text(encoding="utf-8")
    table = [line for line in text.splitlines() if line.startswith(("| plain ", "| both "))]
    assert len(table) == 2 + 2 * 2 * 2  # the main table, and per run x shape x feature
    assert "anchor, given soft clip" not in text and "`cmd`" in text
    # The switches column is the two configurations diffed: what differs between them.
    assert "| plain | acord.anchor_weight=0, acord.soft_clip=false |" in text
    assert sorted(figures["figures"]) == ["maps_heart.png", "maps_house.png"]
    assert all((out.with_suffix("") / name).stat().st_size > 0 for name in figures["figures"])
    # A written reading is added by re-rendering from figures.json, measuring nothing.
    from acord_bench.cli import main

    (out.with_suffix("") / "notes.md").write_text(
        "## Reading\n\nthe anchor helps\n", encoding="utf-8"
    )
    assert main(["ablation-report", "--render-only", "--out", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == text + "\n## Reading\n\nthe anchor helps\n"
    assert main(["ablation-report", "--out", str(out)]) == 2  # no runs, not render-only


def test_ablation_report_reuses_runs_measured_from_the_same_manifest(
    tmp_path: Path, tiny_sac: dict, tiny_eval: dict, monkeypatch: pytest.MonkeyPatch
) -> None:
    from acord_bench.evaluation import ablation

    # An open run: the page also holds the scripted tracer's reference, reused with the runs.
    first = _tiny_run(
        tmp_path / "first",
        _config(
            {
                "task.protocol": "open",
                "reward.smoothness": 0.3,
                "head.action_frame": "waypoint",
                "shaping": [{"kind": "lateral_penalty", "weight": 2.0}],
            }
        ),
        tiny_sac,
        tiny_eval,
    )
    out = tmp_path / "abl.md"
    params = {"episodes": 1, "levels": 2, "others": (0.5, 1.0)}
    write_ablation_report([first], out, **params)
    figures = json.loads((tmp_path / "abl" / "figures.json").read_text(encoding="utf-8"))
    rows, tracer = figures["rows"], figures["tracer_open"]
    assert tracer is not None
    # One run: its configuration diffed against the defaults of its protocol.
    assert (
        "head.action_frame=waypoint, reward.smoothness=0.3, shaping.lateral_penalty.weight=2"
    ) in out.read_text(encoding="utf-8")
    # A page measured before this code named a setting: the reused run's configuration is
    # read from its manifest again, so the row names it.
    for run in figures["runs"]:
        del run["training"]["switches"]["head.action_frame"]
    (tmp_path / "abl" / "figures.json").write_text(json.dumps(figures), encoding="utf-8")

    def measured_again(*args: object, **kwargs: object) -> None:
        raise AssertionError("re-measured a run figures.json already holds")

    monkeypatch.setattr(ablation, "evaluate_run", measured_again)
    monkeypatch.setattr(ablation, "tracer_reference", measured_again)
    write_ablation_report([first], out, **params)
    again = json.loads((tmp_path / "abl" / "figures.json").read_text(encoding="utf-8"))
    assert again["rows"] == rows and again["reused_runs"] == 1
    assert again["tracer_open"] == tracer
    assert "1 of the 1 runs taken from an earlier measurement" in out.read_text(encoding="utf-8")
    with pytest.raises(AssertionError, match="re-measured"):
        write_ablation_report([first], out, fresh=True, **params)
    with pytest.raises(AssertionError, match="re-measured"):  # other parameters: measured anew
        write_ablation_report([first], out, episodes=2, levels=2, others=(0.5, 1.0))
    # A page measured under another scoring version (the env changed since) is not reused.
    monkeypatch.setattr("acord_bench.metrics.SCORING_VERSION", "0")
    with pytest.raises(AssertionError, match="re-measured"):
        write_ablation_report([first], out, **params)


def _row(
    name: str,
    anchor: float,
    clip: bool,
    smoothness: float,
    steps: int = 40_000,
    press_on_axis: float = 0.5,
    min_slope: float = 0.0,
) -> dict[str, object]:
    return {
        "name": name,
        "protocol": "paper",
        "seed": 0,
        "steps": steps,
        "acord.anchor_weight": anchor,
        "acord.soft_clip": clip,
        "reward.smoothness": smoothness,
        "press_on_axis": press_on_axis,
        "acord.min_slope": min_slope,
    }


def test_addition_effects_pair_runs_by_their_recorded_switches() -> None:
    rows = [
        _row("a", 0, False, 0.3, press_on_axis=0.4),
        _row("b", 1, False, 0.3),
        _row("c", 0, True, 0.3),
        _row("d", 1, True, 0.3, press_on_axis=0.9),
        _row("e", 1, True, 0.0),
        _row("shipped", 1, True, 0.3, steps=90_000),
        _row("f", 0, False, 0.3, min_slope=0.5),
        _row("g", 1, True, 0.3, min_slope=0.5),
    ]
    pairs = [(label.split(" (")[0], a["name"], b["name"]) for label, a, b in addition_effects(rows)]
    assert pairs == [
        ("anchor, alone", "a", "b"),
        ("soft clip, alone", "a", "c"),
        ("slope floor, alone", "a", "f"),
        ("anchor, given soft clip", "c", "d"),
        ("soft clip, given anchor", "b", "d"),
        ("slope floor, given anchor and soft clip", "d", "g"),
        ("smoothness 0.3", "e", "d"),
    ]  # never the 90k-step run


def test_summarise_takes_the_worse_shape(tmp_path: Path) -> None:
    def feature(name: str, on_axis: float, rhos: list[float]) -> dict[str, object]:
        return {
            "feature": name,
            "in_axis_share_other_0.5": on_axis,
            "rho_other_0.5": rhos[0],
            "rho_all_others": rhos,
            "lowest": 0.001,
            "highest": 0.008,
        }

    run = {
        "name": "r",
        "training": {
            "protocol": "paper",
            "seed": 0,
            "steps": 10,
            "wall_time_s": 5.0,
            "steps_per_s": 2.0,
            "switches": {"acord.anchor_weight": 1.0},
        },
        "completion": {"completion": 0.9, "episodes": 4, "smoothness": {}},
        "maps": {
            "shapes": {
                s: {
                    "features": [feature("press", a, [r, 0.5]), feature("pitch", 1.0, [1.0, 1.0])],
                    "held_k_completion": a,
                }
                for s, a, r in (("heart", 0.7, 0.9), ("house", 0.6, 1.0))
            }
        },
        "step_response": {
            "max_t90_s": 1.2,
            "median_t90_s": 0.5,
            "steps": [{"t90_s": 0.5}, {"t90_s": None}],
        },
    }
    row = summarise(run)
    assert (row["press_on_axis"], row["press_rho"], row["press_worst_rho"]) == (0.6, 0.9, 0.5)
    assert row["t90_missing"] == 1 and row["steps_per_s"] == 2.0
    assert row["held_k_completion"] == 0.6


def test_ablation_report_parser() -> None:
    from acord_bench.cli import build_parser

    args = build_parser().parse_args(["ablation-report", "runs/a", "runs/b", "--episodes", "3"])
    assert args.runs == [Path("runs/a"), Path("runs/b")] and args.episodes == 3
    assert args.out == Path("results/acord-ablation.md") and args.levels == 11


def test_tracer_reference_and_the_open_target() -> None:
    from acord_bench.evaluation.ablation import OPEN_CHATTER_MARGIN, open_gate, tracer_reference

    tracer = tracer_reference(1)
    assert tracer["episodes"] == 2 and tracer["completion"] == 1.0
    assert 0.9 < tracer["path_ratio"] < 1.1 and 0.0 <= tracer["chatter"] < 2.0
    smooth = {"completion": 1.0, "path_ratio": 1.05, "chatter": tracer["chatter"]}
    assert open_gate(smooth, tracer) == []
    assert open_gate({**smooth, "path_ratio": 0.85}, tracer)[0].startswith("path")  # cut corners
    shaky = {
        "completion": 0.5,
        "path_ratio": 1.3,
        "chatter": tracer["chatter"] + OPEN_CHATTER_MARGIN + 0.1,
    }
    assert [p.split()[0] for p in open_gate(shaky, tracer)] == ["completion", "path", "chatter"]


def test_an_addition_trained_on_two_seeds_is_summarised_across_them() -> None:
    from acord_bench.evaluation.ablation_report import effects_across_seeds

    rows = [
        _row("a0", 0, False, 0.3, press_on_axis=0.4),
        _row("f0", 0, False, 0.3, min_slope=0.5),
        _row("b0", 1, False, 0.3),
    ]
    rows += [
        {**_row("a1", 0, False, 0.3, press_on_axis=0.5), "seed": 1},
        {**_row("f1", 0, False, 0.3, min_slope=0.5), "seed": 1},
    ]
    rows[1]["press_on_axis"], rows[4]["press_on_axis"] = 0.8, 0.7
    repeated = effects_across_seeds(addition_effects(rows))
    # The anchor was trained on seed 0 alone: no summary; the slope floor on both.
    assert [(label.split(" (")[0], seeds) for label, seeds, _ in repeated] == [
        ("slope floor, alone", [0, 1])
    ]
    assert np.allclose(repeated[0][2]["press_on_axis"], [40.0, 20.0])


def test_ablation_report_names_a_run_it_cannot_read_before_measuring_any(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A missing run, a folder without policy.json or a damaged policy used to be an
    unexpected FileNotFoundError after the runs before it were measured (minutes each)."""
    from acord_bench.cli import main

    out = tmp_path / "abl" / "abl.md"
    empty = tmp_path / "empty"
    empty.mkdir()
    damaged = tmp_path / "damaged"
    damaged.mkdir()
    (damaged / "policy.json").write_text("{not json", encoding="utf-8")
    import acord_bench.policies

    shipped = str(Path(acord_bench.policies.__file__).parent / "trained" / "acord-paper.json")
    for bad, says in (
        (tmp_path / "nonexistent", "no such file"),
        (empty, "holds no policy.json"),
        (damaged, "policy.json"),
    ):
        code = main(["ablation-report", shipped, str(bad), "--episodes", "1", "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 2 and says in err and "unexpected" not in err, err
        assert not (tmp_path / "abl").exists()  # nothing made, nothing measured
