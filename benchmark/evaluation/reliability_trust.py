"""Reliability probes of files that could be trusted wrongly: policies and training
checkpoints that carry code or were tampered with, and recordings and study data that lie.
Baselines are :mod:`.reliability_baselines`.
"""

from __future__ import annotations

import json
import pickle
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

from acord_bench.evaluation.reliability import Probe, Sandbox
from acord_bench.evaluation.reliability_checks import exists, file_holds
from acord_bench.evaluation.reliability_kit import (
    HUMAN,
    POLICIES,
    Setup,
    _set,
    api_err,
    argv,
    err,
    files,
    ok,
    recording,
    study,
)
from acord_bench.evaluation.reliability_sources import LINE


class _Marker:
    """Pickled, it runs ``open(path, 'w')`` when unpickled: the file must never appear."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self) -> tuple[Any, ...]:
        return (exec, (f"open({self.path!r}, 'w').write('ran')",))


def _pickle_checkpoint(sb: Sandbox) -> None:
    """An older acord-bench's checkpoint (SB3's pickles), crafted to run code when read."""
    folder = sb.s / "out" / "checkpoint"
    folder.mkdir(parents=True)
    payload = pickle.dumps(_Marker(str(sb.s / "PWNED")))
    (folder / "replay_buffer.pkl").write_bytes(payload)
    import zipfile

    with zipfile.ZipFile(folder / "model.zip", "w") as zf:
        zf.writestr("data", json.dumps({"policy_class": {":serialized:": payload.hex()}}))
        zf.writestr("pytorch_variables.pth", payload)
    import hashlib

    digests = {
        n: hashlib.sha256((folder / n).read_bytes()).hexdigest()
        for n in ("model.zip", "replay_buffer.pkl")
    }
    (folder / "state.json").write_text(
        json.dumps(
            {
                "kind": "acord-bench/training-checkpoint",
                "format_version": 1,
                "num_timesteps": 10,
                "seed": 0,
                "wall_time_s": 1.0,
                "sha256": digests,
            }
        ),
        encoding="utf-8",
    )


def _pickled_policy(sb: Sandbox) -> None:
    """A copy of the shipped acord-paper policy whose weights file is a pickle that runs
    code, its manifest's sha256 updated to match."""
    import hashlib

    from acord_bench.policies.serving import shipped_policy_path

    src = Path(shipped_policy_path("acord-paper"))
    out = sb.s / "pol"
    out.mkdir()
    weights = out / "acord-paper.pt"
    weights.write_bytes(pickle.dumps(_Marker(str(sb.s / "PWNED"))))
    manifest = json.loads(src.with_suffix(".json").read_text(encoding="utf-8"))
    manifest["weights"]["sha256"] = hashlib.sha256(weights.read_bytes()).hexdigest()
    (out / "acord-paper.json").write_text(json.dumps(manifest), encoding="utf-8")


def _shipped_copy(edit: Callable[[Path, Path], None]) -> Setup:
    def setup(sb: Sandbox) -> None:
        from acord_bench.policies.serving import shipped_policy_path

        src = Path(shipped_policy_path("acord-paper"))
        out = sb.s / "pol"
        out.mkdir()
        for suffix in (".json", ".pt"):
            shutil.copy(src.with_suffix(suffix), out / f"acord-paper{suffix}")
        edit(out / "acord-paper.json", out / "acord-paper.pt")

    return setup


def _flip_byte(manifest: Path, weights: Path) -> None:
    data = bytearray(weights.read_bytes())
    data[len(data) // 2] ^= 0xFF
    weights.write_bytes(bytes(data))


def _truncate_manifest(manifest: Path, weights: Path) -> None:
    manifest.write_text(manifest.read_text(encoding="utf-8")[:40], encoding="utf-8")


def _manifest_edit(edit: Callable[[dict[str, Any]], None]) -> Callable[[Path, Path], None]:
    """A manifest edit of a shipped copy (its weights untouched: their sha256 still holds)."""

    def apply(manifest: Path, weights: Path) -> None:
        data = json.loads(manifest.read_text(encoding="utf-8"))
        edit(data)
        manifest.write_text(json.dumps(data), encoding="utf-8")

    return apply


def _nested_manifest(manifest: Path, weights: Path) -> None:
    manifest.write_text("[" * 100_000 + "]" * 100_000, encoding="utf-8")


def _zeroed_weights(manifest: Path, weights: Path) -> None:
    """1 KiB of zeros (torch reads it as its legacy tar format, only unsafely), the
    manifest's sha256 made to match."""
    import hashlib

    weights.write_bytes(bytes(1024))
    data = json.loads(manifest.read_text(encoding="utf-8"))
    data["weights"]["sha256"] = hashlib.sha256(weights.read_bytes()).hexdigest()
    manifest.write_text(json.dumps(data), encoding="utf-8")


def policy_probes() -> list[Probe]:
    s = POLICIES
    load = (
        "from acord_bench.controllers.acord import AcordController\n"
        "AcordController(policy='$S/pol/acord-paper.json')"
    )
    return [
        err(
            s,
            "train --resume of a crafted pickle checkpoint",
            argv("train acord --steps 20 --resume --no-progress --out $S/out"),
            "pickle format",
            setup=_pickle_checkpoint,
            writes=("out/tensorboard",),
            mine=("out/checkpoint/model.zip", "out/checkpoint/replay_buffer.pkl"),
            timeout_s=180,
        ),
        err(
            s,
            "train into a folder with a crafted pickle checkpoint",
            argv("train acord --steps 20 --no-progress --out $S/out"),
            "pickle format",
            setup=_pickle_checkpoint,
            writes=("out/tensorboard",),
            mine=("out/checkpoint/model.zip", "out/checkpoint/replay_buffer.pkl"),
            timeout_s=180,
        ),
        err(
            s,
            "train --resume with nothing to resume",
            argv("train acord --steps 20 --resume --no-progress --out $S/out"),
            "resume",
            timeout_s=180,
        ),
        err(
            s,
            "train --resume of a checkpoint whose state.json is garbage",
            argv("train acord --steps 20 --resume --no-progress --out $S/out"),
            "state.json",
            setup=files(out__checkpoint__state_dot_json="{not json"),
            mine=("out/checkpoint/state.json",),
            writes=("out/tensorboard",),
            timeout_s=180,
        ),
        api_err(
            s,
            "policy whose weights are a pickle running code",
            load,
            "which are never loaded",
            setup=_pickled_policy,
            writes=(),
        ),
        err(
            s,
            "unseen-report --policy whose weights are a pickle running code",
            argv(
                "unseen-report --protocol paper --policy $S/pol/acord-paper.json",
                "--out $S/out/u.md",
            ),
            "which are never loaded",
            setup=_pickled_policy,
            timeout_s=120,
        ),
        api_err(
            s,
            "policy with a flipped byte",
            load,
            "sha256",
            setup=_shipped_copy(_flip_byte),
            writes=(),
        ),
        api_err(
            s,
            "policy with a truncated manifest",
            load,
            "acord-paper.json",
            setup=_shipped_copy(_truncate_manifest),
            writes=(),
        ),
        api_err(s, "policy manifest missing", load, "acord-paper.json", writes=()),
        *(
            api_err(s, name, load, says, setup=_shipped_copy(edit), writes=())
            for name, edit, says in (
                (
                    "policy manifest whose weights.file is a path",
                    _manifest_edit(_set("weights", "file", value="/etc/passwd")),
                    "weights.file must be the name of a file next to the manifest",
                ),
                (
                    "policy manifest nested past the recursion limit",
                    _nested_manifest,
                    "is unreadable",
                ),
                (
                    "policy manifest with a layer of 10^7 units",
                    _manifest_edit(
                        _set("architecture", "actor", "hidden_sizes", value=[10**7, 10**7])
                    ),
                    "parameters, more than the",
                ),
                (
                    "policy manifest with a negative layer",
                    _manifest_edit(_set("architecture", "actor", "hidden_sizes", value=[-1, 256])),
                    "whole numbers from 1",
                ),
                (
                    "policy manifest whose observation_scale is NaN",
                    _manifest_edit(_set("extra", "observation_scale", value=[float("nan")] * 24)),
                    "observation_scale must be positive finite",
                ),
                (
                    "policy manifest whose k_slice is text",
                    _manifest_edit(_set("behavior", "k_slice", value="x")),
                    "two behaviour k's",
                ),
                (
                    "policy weights torch reads only unsafely",
                    _zeroed_weights,
                    "damaged, or holds objects",
                ),
            )
        ),
        err(
            s,
            "train --seed past what the generators take",
            argv("train acord --steps 20 --seed 4294967296 --no-progress --out $S/out"),
            "from 0 to 4294967295",
            writes=(),
        ),
    ]


def human_probes() -> list[Probe]:
    s = HUMAN
    replay = argv(
        "episode --controller acord --scenario $S/line.toml --user $S/rec.json", "--out $S/out"
    )

    def bad(name: str, edit: Callable[[dict[str, Any]], Any], says: str) -> Probe:
        return err(
            s,
            f"recording: {name}",
            replay,
            says,
            setup=recording(edit),
            mine=("rec.json",),
            writes=(),
        )

    def bad_text(name: str, text: str, says: str) -> Probe:
        def setup(sb: Sandbox) -> None:
            sb.write("rec.json", text)
            sb.write("line.toml", LINE)

        return err(
            s, f"recording: {name}", replay, says, setup=setup, mine=("rec.json",), writes=()
        )

    def backwards(d: dict[str, Any]) -> None:
        d["t"][4] = 0.01

    def reversed_progress(d: dict[str, Any]) -> None:
        d["progress"][-1] = 0.01

    report = argv("study-report $S/study --fit none --out $S/out/r.md")

    def twice(folder: Path) -> None:
        shutil.copytree(folder / "P1", folder / "P1-again")

    def damage(folder: Path) -> None:
        trial = next(p for p in (folder / "P1").iterdir() if p.name.startswith("01-"))
        (trial / "paint.npz").write_bytes(b"not a zip")

    def practice_only(folder: Path) -> None:
        for trial in (folder / "P1").iterdir():
            if trial.is_dir() and not trial.name.startswith("practice-"):
                shutil.rmtree(trial)

    # as the study was started (the fixture's relative paths; the sandbox is the cwd)
    study_cmd = argv(
        "study --participant P1 --controllers acord --scenarios line.toml",
        "--direct --script script.toml --no-questions --speed max --out $S/study",
    )
    p1 = ("study/P1/participant.json",)
    return [
        ok(
            s,
            "a recording replays on its own scenario",
            replay,
            "exit 0; the episode replayed",
            exists("out/scores.json"),
            setup=recording(),
            mine=("rec.json",),
        ),
        bad("NaN time", _set("t", 3, value=float("nan")), "field 't[3]'"),
        bad("infinite progress", _set("progress", 5, value=float("inf")), "field 'progress[5]'"),
        bad("NaN input", _set("inputs", 7, 1, value=float("nan")), "field 'inputs[7][1]'"),
        bad("time running backwards", backwards, "field 't[4]'"),
        bad("progress above 1", _set("progress", 10, value=1.5), "field 'progress[10]'"),
        bad("progress going back", reversed_progress, "never goes back"),
        bad("boolean seed", _set("seed", value=True), "field 'seed'"),
        bad("boolean input", _set("inputs", 2, 0, value=True), "field 'inputs[2][0]'"),
        bad("input out of range", _set("inputs", 2, 0, value=1.5), "field 'inputs[2][0]'"),
        bad("string control period", _set("control_dt", value="0.05"), "field 'control_dt'"),
        bad("a newer format", _set("format_version", value=99), "newer"),
        bad("unknown field", _set("wobble", value=1), "unknown field"),
        bad("right-to-left override in its name", _set("name", value="a\u202eb"), "field 'name'"),
        bad(
            "two lines as a participant", _set("participant", value="P1\nP2"), "field 'participant'"
        ),
        bad(
            "questionnaire answer out of range",
            _set("questionnaire", value={"in_control": 9}),
            "questionnaire.in_control",
        ),
        bad_text("not JSON", "{", "not valid JSON"),
        bad_text("empty file", "", "not valid JSON"),
        bad_text("nested too deeply", "[" * 100_000 + "]" * 100_000, "nested too deeply"),
        err(
            s,
            "replayed on another scenario",
            argv("episode --controller acord --scenario heart --user $S/rec.json", "--out $S/out"),
            "recorded on scenario",
            setup=recording(),
            mine=("rec.json",),
        ),
        err(
            s,
            "replayed under another protocol",
            (*replay[:-2], "--protocol", "open", "--out", "$S/out"),
            "under protocol 'paper'",
            setup=recording(),
            mine=("rec.json",),
        ),
        err(
            s,
            "replayed in a sweep on another scenario",
            argv(
                "run --controllers acord --scenarios heart --users $S/rec.json",
                "--seeds 1 --workers 1 --no-report --out $S/out",
            ),
            "recorded on scenario",
            setup=recording(),
            mine=("rec.json",),
        ),
        err(
            s,
            "replayed by a controller of another input",
            argv(
                "episode --controller shared_autonomy --scenario $S/line.toml",
                "--user $S/rec.json --out $S/out",
            ),
            "holds sliders input",
            setup=recording(),
            mine=("rec.json",),
        ),
        err(
            s,
            "study-report of an empty folder",
            report,
            "holds no study trials",
            setup=lambda sb: (sb.s / "study").mkdir() and None,
            writes=(),
        ),
        err(s, "study-report of no folder", report, "is not a folder", writes=()),
        err(
            s,
            "study-report of practice runs only",
            report,
            "no study trials",
            setup=study(then=practice_only),
            writes=(),
        ),
        err(
            s,
            "study-report of a participant counted twice",
            report,
            "counted twice",
            setup=study(then=twice),
            writes=(),
        ),
        err(
            s,
            "study-report of a damaged painting",
            report,
            "cannot be read",
            setup=study(then=damage),
            writes=(),
        ),
        ok(
            s,
            "study-report of a study",
            report,
            "exit 0; the report written",
            file_holds("out/r.md", "# Study report"),
            setup=study(),
        ),
        err(
            s,
            "a study id used again",
            study_cmd,
            "never replaced",
            setup=study(),
            mine=p1,
            writes=(),
        ),
        err(
            s,
            "a finished study resumed",
            (*study_cmd, "--resume"),
            "is finished",  # nothing run again, nothing written: said, not a silent exit 0
            setup=study(),
            mine=p1,
            writes=(),
        ),
        err(
            s,
            "a study resumed with other settings",
            (*study_cmd[:-2], "--seed", "4", "--resume", "--out", "$S/study"),
            "--seed",
            setup=study(),
            mine=p1,
            writes=(),
        ),
    ]
