"""Inputs to the learning side that must be refused in one line: a weights file that is not
plain tensors (never unpickled, whatever it holds), and training switches that are no
number (NaN and infinity pass every range check, SB3 reads any float as an entropy
coefficient)."""

from __future__ import annotations

import hashlib
import json
import math
import pickle
import shutil
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from acord_bench.errors import CheckpointError, ConfigFileError
from acord_bench.policies.config_files import build_config


class _RunsCode:
    """Pickled, it writes ``path`` when unpickled."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self) -> tuple[object, ...]:
        return (exec, (f"open({self.path!r}, 'w').write('ran')",))


def _policy_with_weights(folder: Path, weights: bytes) -> Path:
    """A copy of the shipped acord-paper manifest over ``weights``, its sha256 matching (the
    attacker updates the hash too)."""
    from acord_bench.policies.serving import shipped_policy_path

    source = Path(shipped_policy_path("acord-paper"))
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "acord-paper.pt").write_bytes(weights)
    manifest = json.loads(source.with_suffix(".json").read_text(encoding="utf-8"))
    manifest["weights"]["sha256"] = hashlib.sha256(weights).hexdigest()
    path = folder / "acord-paper.json"
    path.write_text(json.dumps(manifest), encoding="utf-8")
    return path


def _refusal(manifest: Path) -> str:
    from acord_bench.controllers.acord import AcordController

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # torch's pickle-protocol warning must not escape
        with pytest.raises(CheckpointError) as info:
            AcordController(policy=manifest)
    return str(info.value)


@pytest.mark.parametrize("protocol", range(2, pickle.HIGHEST_PROTOCOL + 1))
def test_weights_that_pickle_code_are_refused_unread(tmp_path: Path, protocol: int) -> None:
    marker = tmp_path / "ran"
    manifest = _policy_with_weights(
        tmp_path / "p", pickle.dumps(_RunsCode(marker), protocol=protocol)
    )
    message = _refusal(manifest)
    assert "never loaded" in message and "acord-paper.pt" in message
    assert "weights_only" not in message  # torch's advice would run the file's code
    assert "\n" not in message
    assert not marker.exists()
    shutil.rmtree(tmp_path / "p")


@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(data=st.binary(max_size=400))
def test_any_bytes_as_weights_are_one_line(tmp_path: Path, data: bytes) -> None:
    message = _refusal(_policy_with_weights(tmp_path / hashlib.sha256(data).hexdigest()[:8], data))
    assert "acord-paper.pt" in message and "\n" not in message and "weights_only" not in message


def test_one_reader_refuses_a_bad_tensor_file_in_each_callers_words(tmp_path: Path) -> None:
    """Policy weights and a training checkpoint's tensors are read by one reader
    (``policies.actor.load_tensors``); each caller's error says what it said before."""
    import torch

    from acord_bench.policies.actor import load_tensors
    from acord_bench.policies.checkpoint_checks import _read_tensors

    marker = tmp_path / "ran"
    code, cut, bare, good = (tmp_path / f"{n}.pt" for n in ("code", "cut", "bare", "ok"))
    code.write_bytes(pickle.dumps(_RunsCode(marker)))
    torch.save(torch.zeros(3), bare)
    torch.save({"actor.w": torch.arange(3.0)}, good)
    cut.write_bytes(good.read_bytes()[:-30])  # a download cut short

    def refusal(read: object, path: Path) -> str:
        assert callable(read)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # torch's pickle-protocol warning must not escape
            with pytest.raises(CheckpointError) as info:
                read(path)
        message = str(info.value)
        assert "\n" not in message and "weights_only" not in message
        return message

    def checkpoint(path: Path) -> object:
        return _read_tensors(path, "cpu")

    never = "it is damaged, or holds objects other than {} (code, perhaps), which are never loaded"
    assert refusal(load_tensors, code) == (
        f"cannot read weights file {code}: {never.format('tensors')}; "
        "use a policy written by acord-bench train"
    )
    assert refusal(checkpoint, code) == (
        f"{code} cannot be read as tensors: {never.format('tensors and numbers')}"
    )
    torch_says = "(RuntimeError: PytorchStreamReader failed reading zip archive"
    assert refusal(load_tensors, cut).startswith(f"cannot read weights file {cut} {torch_says}")
    assert refusal(checkpoint, cut).startswith(f"{cut} cannot be read as tensors {torch_says}")
    for read in (load_tensors, checkpoint):
        assert refusal(read, bare) == (
            f"{bare} holds a torch.float32 tensor of shape [3], not a dict of tensors"
        )
    assert not marker.exists()
    assert torch.equal(load_tensors(good)["actor.w"], torch.arange(3.0))


#: Every number a training configuration takes, by its dotted key (and the protocol it needs).
_FLOATS = [
    "reward.failure_scale",
    "reward.smoothness",
    "reward.hold_penalty",
    "sac.learning_rate",
    "sac.gamma",
    "sac.tau",
    "head.action_filter",
    "acord.anchor_weight",
    "acord.min_slope",
    "acord.temporal_smoothness",
    "reward.heading_cos",
    "head.speed_cap",
]


@given(name=st.sampled_from(_FLOATS), value=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_a_setting_that_is_no_finite_number_is_refused(name: str, value: float) -> None:
    with pytest.raises(ConfigFileError, match=f"{name}.*must be a finite number"):
        build_config("acord", {"task.protocol": "open", name: value})


@pytest.mark.parametrize("spec", ["-1", "0", "nan", "inf", "auto_-0.1", "auto_", "lots"])
def test_an_entropy_coefficient_sb3_would_take_but_is_none_is_refused(spec: str) -> None:
    with pytest.raises(ConfigFileError, match="sac.ent_coef.*must be auto, auto_X"):
        build_config("acord", {"sac.ent_coef": spec})


@pytest.mark.parametrize("spec", ["auto", "auto_0.05", "0.1", "1e-3"])
def test_entropy_coefficients_sb3_documents_are_taken(spec: str) -> None:
    assert build_config("acord", {"sac.ent_coef": spec}).sac.ent_coef == spec


def test_train_refuses_nan_at_the_command_line_before_training(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    from acord_bench.cli import main

    code = main(
        [
            "train",
            "acord",
            "--steps",
            "5",
            "--set",
            "acord.anchor_weight=nan",
            "--no-progress",
            "--out",
            str(tmp_path / "run"),
        ]
    )
    err = [x for x in capsys.readouterr().err.splitlines() if not x.startswith("pybullet")]
    assert code == 2 and len(err) == 1
    assert "acord.anchor_weight" in err[0] and "must be a finite number" in err[0]
    assert not (tmp_path / "run" / "policy.json").exists()
