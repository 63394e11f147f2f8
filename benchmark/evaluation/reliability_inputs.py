"""Reliability probes of what a user types: bad numbers and unknown names. Malformed data
files are :mod:`.reliability_data_files`.
"""

from __future__ import annotations

from acord_bench.evaluation.reliability import Probe
from acord_bench.evaluation.reliability_kit import (
    NAMES,
    NUMBERS,
    Q,
    argv,
    episode_of,
    err,
    files,
    plugins,
    scenario_file,
)
from acord_bench.evaluation.reliability_sources import SCRIPT


def numbers() -> list[Probe]:
    s = NUMBERS
    return [
        err(
            s,
            "press NaN",
            argv("trace --press nan --out $S/out"),
            "--press must be a finite number",
        ),
        err(
            s,
            "press infinite",
            argv("trace --press inf --out $S/out"),
            "--press must be a finite number",
        ),
        err(
            s,
            "press too deep",
            argv("trace --press 50 --out $S/out"),
            "--press must be in [-10, 12]",
        ),
        err(
            s,
            "pitch out of axis",
            argv("trace --pitch 90 --out $S/out"),
            "--pitch must be in [-45, 45]",
        ),
        err(s, "zero speed", argv("trace --speed 0 --out $S/out"), "--speed must be in (0, 500]"),
        err(
            s,
            "negative speed",
            argv("trace --speed -5 --out $S/out"),
            "--speed must be in (0, 500]",
        ),
        err(
            s,
            "fractional seed",
            argv("trace --seed 1.5 --out $S/out"),
            "--seed must be a whole number",
        ),
        err(
            s,
            "negative seed",
            argv("episode --controller tracer --seed -1 --out $S/out"),
            "--seed must be 0 or more",
        ),
        err(s, "negative seed in a list", q(seeds="-1,2"), "seeds must be 0 or more"),
        err(s, "duplicate seeds", q(seeds="0,1,1"), "seed 1 is given twice"),
        err(s, "zero seeds", q(seeds="0"), "--seeds count must be 1 or more"),
        err(s, "empty seed range", q(seeds="5-2"), "is empty (end before start)"),
        err(s, "seeds not a number", q(seeds="abc"), "--seeds takes a count"),
        err(s, "too many seeds", q(seeds="200000"), "more than 100,000 seeds"),
        err(
            s,
            "huge sweep without --yes",
            argv(
                "run --controllers tracer --scenarios heart,house --users steady",
                "--seeds 60000 --no-report --out $S/out",
            ),
            "--yes",
        ),
        err(s, "zero workers", q(workers="0"), "--workers must be from 1 to"),
        err(s, "huge workers", q(workers="100000"), "--workers must be from 1 to"),
        err(
            s,
            "negative episode timeout",
            q(episode_timeout="-1"),
            "--episode-timeout must be above 0",
        ),
        err(
            s,
            "NaN episode timeout",
            q(episode_timeout="nan"),
            "--episode-timeout must be a finite number",
        ),
        err(
            s,
            "empty name list",
            argv("run --scenarios '' --out $S/out"),
            "expected one or more comma-separated names",
        ),
        err(
            s,
            "zero training steps",
            argv("train acord --steps 0 --out $S/out"),
            "--steps must be 1 or more",
        ),
        err(
            s,
            "zero checkpoint interval",
            argv("train library --checkpoint-every 0 --out $S/out"),
            "--checkpoint-every must be 1 or more",
        ),
        err(
            s,
            "NaN anchor weight",
            argv(
                "train acord --steps 5 --set acord.anchor_weight=nan", "--no-progress --out $S/out"
            ),
            "anchor_weight': must be a finite number",
            timeout_s=180,
        ),
        err(
            s,
            "negative entropy coefficient",
            argv(
                "train library --steps 5 --set 'sac.ent_coef=\"-1\"' --no-progress", "--out $S/out"
            ),
            "ent_coef': must be auto, auto_X",
            timeout_s=180,
        ),
        err(
            s,
            "entropy coefficient not a number",
            argv("train acord --steps 5 --set sac.ent_coef=lots --no-progress", "--out $S/out"),
            "ent_coef': must be auto, auto_X",
            timeout_s=180,
        ),
        err(
            s,
            "infinite smoothness",
            argv("train acord --steps 5 --set reward.smoothness=inf --no-progress", "--out $S/out"),
            "smoothness': must be a finite number",
            timeout_s=180,
        ),
        err(s, "zero speed steps", argv("speed --steps 0"), "--steps must be 1 or more"),
        err(
            s,
            "zero condition-report seeds",
            argv("condition-report --controller tracer --seeds 0 --out $S/out/c.md"),
            "--seeds count must be 1 or more",
        ),
        err(
            s,
            "zero learned-report episodes",
            argv("learned-report --episodes 0 --out $S/out"),
            "--episodes must be 1 or more",
        ),
        err(
            s,
            "play speed NaN",
            argv(
                "play --controller acord --direct --script $S/script.toml --speed nan",
                "--out $S/out",
            ),
            "--speed must be a number above 0",
            setup=files(script_dot_toml=SCRIPT),
        ),
        err(
            s,
            "study speed NaN",
            argv(
                "study --participant P1 --direct --script $S/script.toml --speed nan",
                "--out $S/out",
            ),
            "--speed must be a number above 0",
            setup=files(script_dot_toml=SCRIPT),
        ),
        err(
            s,
            "play speed zero",
            argv(
                "play --controller acord --direct --script $S/script.toml --speed 0", "--out $S/out"
            ),
            "--speed must be a number above 0",
            setup=files(script_dot_toml=SCRIPT),
        ),
        err(
            s,
            "tiny waypoint spacing",
            episode_of("$S/s.toml"),
            "field 'task.waypoint_spacing_mm': must be between 1 and 50",
            setup=scenario_file("waypoint_spacing_mm = 8.0", "waypoint_spacing_mm = 0.01"),
        ),
        err(
            s,
            "huge template width",
            episode_of("$S/s.toml"),
            "field 'task.template_width_mm': must be between 0.5 and 12",
            setup=scenario_file("template_width_mm = 1.5", "template_width_mm = 300.0"),
        ),
        err(
            s,
            "fractional max_steps",
            episode_of("$S/s.toml"),
            "field 'task.max_steps': must be a whole number",
            setup=scenario_file("max_steps = 1800", "max_steps = 1.5"),
        ),
        err(
            s,
            "endless max_steps",
            episode_of("$S/s.toml"),
            "field 'task.max_steps': must be at most 100,000 steps",
            setup=scenario_file("max_steps = 1800", "max_steps = 1000000000"),
        ),
        err(
            s,
            "boolean max_steps",
            episode_of("$S/s.toml"),
            "field 'task.max_steps': must be a whole number",
            setup=scenario_file("max_steps = 1800", "max_steps = true"),
        ),
        err(
            s,
            "NaN scale",
            episode_of("$S/s.toml"),
            "field 'placement.scale': must be a finite number",
            setup=scenario_file("scale = 1.0", "scale = nan"),
        ),
        err(
            s,
            "NaN point",
            episode_of("$S/s.toml"),
            "field 'shape.points_mm[0]'",
            setup=scenario_file("[60.0, 15.0],    # right eave", "[nan, 15.0],"),
        ),
        err(
            s,
            "infinite reach tolerance",
            episode_of("$S/s.toml"),
            "field 'task.reach_tolerance_mm'",
            setup=scenario_file("reach_tolerance_mm = 4.0", "reach_tolerance_mm = inf"),
        ),
    ]


def q(**change: str) -> tuple[str, ...]:
    """``run`` of :data:`Q` with some of its options changed (``--out $S/out``)."""
    words = list(Q)
    for option, value in change.items():
        flag = "--" + option.replace("_", "-")
        if flag in words:
            at = words.index(flag)
            del words[at : at + 2]
        # a value starting with '-' is glued on, or argparse takes it for an option
        words += [f"{flag}={value}"] if value.startswith("-") else [flag, value]
    return ("run", *words, "--out", "$S/out")


def names() -> list[Probe]:
    s = NAMES
    return [
        err(s, "controller typo", q(controllers="acrod"), "Did you mean 'acord'"),
        err(s, "scenario typo", q(scenarios="hart"), "Did you mean 'heart'"),
        err(s, "user typo", q(users="stedy"), "Did you mean 'steady'"),
        err(s, "protocol typo", q(protocol="papr"), "Did you mean 'paper'"),
        err(
            s,
            "episode controller typo",
            argv("episode --controller trcer --out $S/out"),
            "Did you mean 'tracer'",
        ),
        err(
            s,
            "trace scenario typo",
            argv("trace --scenario hous --out $S/out"),
            "Did you mean 'house'",
        ),
        err(
            s,
            "scenario file missing",
            episode_of("$S/nosuch.toml"),
            "nosuch.toml: no such scenario file",
        ),
        err(s, "user file missing", episode_of("house", "$S/nosuch.toml"), "nosuch.toml"),
        err(
            s,
            "scenario that is a device (/dev/null)",
            episode_of("/dev/null"),
            "/dev/null: is not a regular file",
        ),
        err(
            s,
            "scenario name in capitals",
            argv("trace --scenario HEART --out $S/out"),
            "Did you mean 'heart'",
        ),
        err(
            s,
            "plug-in class misspelt",
            argv("episode --controller relplug:Raise --out $S/out"),
            "has no attribute 'Raise'. Did you mean 'Raises'",
            setup=plugins,
        ),
        err(
            s,
            "plug-in given as a file path",
            argv("episode --controller $S/plugins/relplug.py:Raises --out $S/out"),
            "name the module as Python imports it, not its file",
            setup=plugins,
        ),
        err(
            s,
            "plug-in module not installed",
            argv("episode --controller nosuchmod:X --out $S/out"),
            "is the package that provides it installed",
        ),
        err(
            s,
            "plug-in class missing",
            argv("episode --controller relplug:Nope --out $S/out"),
            "has no attribute 'Nope'",
            setup=plugins,
        ),
        err(
            s,
            "plug-in not a controller",
            argv("episode --controller relplug:NotAController --out $S/out"),
            "is not a subclass",
            setup=plugins,
        ),
        err(
            s,
            "play intent typo",
            argv(
                "play --controller acord --intent stedy --direct --script $S/script.toml",
                "--speed max --no-questions --out $S/out",
            ),
            "Did you mean 'steady'",
            setup=files(script_dot_toml=SCRIPT),
        ),
        err(
            s,
            "study controller typo",
            argv(
                "study --participant P1 --controllers acord,librray --direct",
                "--script $S/script.toml --out $S/out",
            ),
            "Did you mean 'library'",
            setup=files(script_dot_toml=SCRIPT),
        ),
        err(s, "train target typo", argv("train acrod --out $S/out"), "invalid choice"),
        err(
            s,
            "reliability class typo",
            argv("reliability-report --only plug-in --out $S/out/r.md"),
            "Did you mean 'plug-ins'",
        ),
    ]
