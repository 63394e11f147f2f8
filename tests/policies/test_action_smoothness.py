from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import torch

from acord_bench.errors import ConfigFileError
from acord_bench.policies.config_files import build_config
from acord_bench.policies.painting_acord import make_painting_acord, train_painting_acord


def _open(weight: float, **more: Any) -> Any:
    return build_config(
        "acord", {"task.protocol": "open", "acord.temporal_smoothness": weight, **more}
    )


def _acord(tiny_sac: dict[str, Any], tiny_eval: dict[str, Any], weight: float) -> Any:
    return make_painting_acord(
        _open(weight),
        sac_kwargs=tiny_sac,
        eval_kwargs=tiny_eval,
        discriminator_kwargs={"hidden_sizes": (8, 8)},
    )


def _batch(acord: Any, n: int = 64) -> tuple[torch.Tensor, torch.Tensor]:
    torch.manual_seed(0)
    dim = acord.model.observation_space.shape[0]
    obs = torch.rand(n, dim)
    return obs, obs + 0.5 * torch.randn(n, dim)


def test_the_term_makes_the_actors_own_updates_smooth_the_policy(
    tiny_sac: dict[str, Any], tiny_eval: dict[str, Any]
) -> None:
    acord = _acord(tiny_sac, tiny_eval, weight=5.0)
    term, buffer, optimizer = (
        acord.temporal_smoothness,
        acord.replay_buffer,
        acord.model.actor.optimizer,
    )
    obs, nxt = _batch(acord)
    buffer.last_samples = type("Batch", (), {"observations": obs, "next_observations": nxt})
    before = float(term.loss(obs, nxt).detach())
    for _ in range(100):  # nothing but the hook puts a gradient there
        optimizer.zero_grad()
        optimizer.step()
    assert before > 0 and float(term.loss(obs, nxt).detach()) < 0.2 * before
    acord.close()


def test_a_change_of_k_alone_is_never_smoothed_away(
    tiny_sac: dict[str, Any], tiny_eval: dict[str, Any]
) -> None:
    acord = _acord(tiny_sac, tiny_eval, weight=1.0)
    obs, _ = _batch(acord)
    nxt = obs.clone()
    nxt[:, -2:] = 1.0 - obs[:, -2:]  # the sliders moved (a resample of k), nothing else
    assert float(acord.temporal_smoothness.loss(obs, nxt).detach()) == 0.0
    nxt[:, 0] += 0.3
    assert float(acord.temporal_smoothness.loss(obs, nxt).detach()) > 0.0
    acord.close()


def test_the_switch_reaches_the_manifest_and_is_refused_where_it_means_nothing(
    tmp_path: Path, tiny_sac: dict[str, Any], tiny_eval: dict[str, Any]
) -> None:
    manifest = train_painting_acord(
        _open(2.0),
        tmp_path / "run",
        steps=300,
        progress_bar=False,
        sac_kwargs=tiny_sac,
        eval_kwargs=tiny_eval,
        discriminator_kwargs={"hidden_sizes": (8, 8)},
    )
    data = json.loads(manifest.read_text(encoding="utf-8"))
    assert data["extra"]["config"]["acord"]["temporal_smoothness"] == 2.0
    with pytest.raises(ConfigFileError, match="acord.temporal_smoothness.*0 or more"):
        _open(-1.0)
    with pytest.raises(ConfigFileError, match="'acord'.*for ACORD"):
        build_config("library", {"acord.temporal_smoothness": 1.0})


def test_the_term_covers_the_axes_the_action_rate_penalty_covers(
    tiny_sac: dict[str, Any], tiny_eval: dict[str, Any]
) -> None:
    # reward.smooth_axes "xy": the action-rate penalty and this term cover x and y alone
    acord = make_painting_acord(
        _open(1.0, **{"reward.smoothness": 1.0, "reward.smooth_axes": "xy"}),
        sac_kwargs=tiny_sac,
        eval_kwargs=tiny_eval,
        discriminator_kwargs={"hidden_sizes": (8, 8)},
    )
    term = acord.temporal_smoothness
    assert term is not None and term.axes == [0, 1]
    obs, nxt = _batch(acord)
    with torch.no_grad():
        held = nxt.clone()
        held[:, -2:] = obs[:, -2:]
        change = acord.model.actor(obs, deterministic=True) - acord.model.actor(
            held, deterministic=True
        )
        assert float(term.loss(obs, nxt)) == pytest.approx(
            float(change[:, :2].pow(2).sum(dim=1).mean()), rel=1e-5
        )
    acord.close()
