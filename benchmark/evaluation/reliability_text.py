"""Reliability probes of names that are markup, formulas or mathtext in the Markdown, the CSV, the
HTML and the figures, and of the gymnasium env's inputs.
"""

from __future__ import annotations

import re

from acord_bench.evaluation.reliability import Finished, Probe
from acord_bench.evaluation.reliability_checks import all_of, exists, file_holds, json_out
from acord_bench.evaluation.reliability_kit import (
    ENV,
    TEXT,
    _named,
    _set,
    api_err,
    api_ok,
    argv,
    chain,
    files,
    line,
    ok,
    recording,
    scenario_file,
)


def _markup(done: Finished) -> tuple[bool, str]:
    board = done.path("out/leaderboard.md").read_text(encoding="utf-8")
    pages = list(done.path("out/report").rglob("index.html"))
    paints = list(done.path("out/report").rglob("paint_*.png"))
    raw = [
        p
        for p in pages
        if "<script>alert" in p.read_text(encoding="utf-8")
        or "<img src=x" in p.read_text(encoding="utf-8")
    ]
    right = "<script>" not in board and "<img" not in board and pages and not raw and bool(paints)
    return bool(right), (
        f"leaderboard.md inert ({'no' if '<script>' not in board else 'raw'} "
        f"<script>), {len(pages)} HTML page(s) inert: {not raw}, "
        f"{len(paints)} paintings drawn"
    )


def text_probes() -> list[Probe]:
    s = TEXT
    run = argv(
        "run --controllers tracer --scenarios $S/s.toml --users steady",
        "--seeds 1 --workers 1 --out $S/out",
    )
    return [
        ok(
            s,
            "scenario named <script>",
            run,
            "exit 0; markup shown as text, figures drawn",
            _markup,
            setup=_named("<script>alert(1)</script>"),
        ),
        ok(
            s,
            "scenario named =HYPERLINK(...)",
            run,
            "exit 0; the CSV cell starts with '",
            all_of(
                file_holds("out/results.csv", "'=HYPERLINK", absent=[",=HYPERLINK"]),
                exists("out/report/index.html"),
            ),
            setup=_named('=HYPERLINK("http://x","y")'),
        ),
        ok(
            s,
            "scenario named with $mathtext$",
            run,
            "exit 0; figures drawn",
            _figures_drawn,
            setup=_named("a $\\frac{1}{0}$ b $x_{"),
        ),
        ok(
            s,
            "scenario named with | and newline-free markdown",
            run,
            "exit 0; the table's rows keep their columns",
            _table_intact,
            setup=_named(_BAD_NAME),
        ),
        ok(
            s,
            "user named <img onerror>",
            argv(
                "run --controllers tracer --scenarios $S/line.toml --users $S/u.toml",
                "--seeds 1 --workers 1 --out $S/out",
            ),
            "exit 0; markup shown as text",
            _markup,
            setup=chain(
                line,
                files(
                    u_dot_toml='[user]\nname = "<img src=x onerror=alert(1)>"'
                    '\npersona = "careful"\nintent = "steady"\n'
                ),
            ),
        ),
        ok(
            s,
            "protocol named <script>",
            argv(
                "run --controllers tracer --scenarios $S/line.toml --users steady",
                "--seeds 1 --workers 1 --protocol $S/p.toml --out $S/out",
            ),
            "exit 0; markup shown as text",
            _markup,
            setup=chain(
                line,
                files(
                    p_dot_toml='[protocol]\nname = "<script>alert(3)</script>"\nxy = "reference"\n'
                ),
            ),
        ),
        ok(
            s,
            "recording named <script>",
            argv(
                "run --controllers acord --scenarios $S/line.toml --users $S/rec.json",
                "--seeds 1 --workers 1 --out $S/out",
            ),
            "exit 0; markup shown as text",
            _markup,
            setup=recording(_set("name", value="<script>alert(4)</script>")),
        ),
    ]


def _figures_drawn(done: Finished) -> tuple[bool, str]:
    paints = list(done.path("out/report").rglob("paint_*.png"))
    bars = list(done.path("out/report").rglob("bars_*.png"))
    return bool(paints and bars), f"exit 0; {len(paints)} paintings, {len(bars)} bar charts"


#: A Markdown table cell boundary: a ``|`` that ``md_text`` did not escape.
_CELL = re.compile(r"(?<!\\)\|")
_BAD_NAME = "a|b|c **bold** [x](javascript:alert(1))"


def _tables(text: str) -> list[list[str]]:
    """The Markdown tables of ``text``: each a run of lines that start with ``|``."""
    tables: list[list[str]] = []
    run: list[str] = []
    for x in [*text.splitlines(), ""]:
        if x.startswith("|"):
            run.append(x)
        elif run:
            tables.append(run)
            run = []
    return tables


def _broken(tables: list[list[str]]) -> list[str]:
    """The rows that have not their table's header's number of cells."""
    return [r for t in tables for r in t[1:] if len(_CELL.split(r)) != len(_CELL.split(t[0]))]


def _table_intact(done: Finished) -> tuple[bool, str]:
    """Every table of the written ``leaderboard.md`` (and of the console's headline table)
    has rows of its header's width, and the scenario's section, its heading the name with
    every ``|`` escaped (read back as the name once ``\\|`` is unescaped), holds a table with
    the tracer's row."""
    board = done.path("out/leaderboard.md").read_text(encoding="utf-8")
    tables, shown = _tables(board), _tables(done.stdout)
    broken = _broken(tables) + _broken(shown)
    lines = board.splitlines()
    heads = [i for i, x in enumerate(lines) if x.startswith("### ")]
    named = [
        i
        for i in heads
        if not _CELL.search(lines[i][4:]) and lines[i][4:].replace("\\|", "|") == _BAD_NAME
    ]
    section = lines[named[0] + 1 : named[0] + 6] if len(named) == 1 else []
    has_row = any(x.startswith("| *tracer*") or x.startswith("| tracer") for x in section)
    right = bool(tables) and bool(shown) and not broken and len(named) == 1 and has_row
    rows = sum(len(t) - 1 for t in tables)
    return right, (
        f"leaderboard.md: {len(tables)} tables, {rows} rows, {len(broken)} of another width "
        f"than their header (console: {len(shown)} table(s)); the name read back from "
        f"{len(named)} escaped heading(s), its table "
        f"{'with' if has_row else 'without'} the tracer's row"
    )


def env_probes() -> list[Probe]:
    s = ENV
    make = (
        "import warnings\nimport gymnasium as gym\nimport numpy as np\n"
        "import acord_bench.scenarios\n"
        "warnings.simplefilter('ignore')\n"
        "env = gym.make('acord_bench/Painting-v0').unwrapped\n"
    )
    return [
        api_ok(
            s,
            "check_env",
            make + "from gymnasium.utils.env_checker import check_env\n"
            "check_env(env)\nprint('{\"passed\": true}')",
            "passes gymnasium's check_env",
            json_out(lambda d: (d["passed"], "passes")),
            shown="python -c: check_env(gym.make('acord_bench/Painting-v0').unwrapped)",
        ),
        api_ok(
            s,
            "step after the end",
            make + "env.reset(seed=0)\nenv._ended = 'truncated'\n"
            'try:\n    env.step(env.action_space.sample())\n    print(\'{"said": ""}\')\n'
            "except RuntimeError as exc:\n"
            "    import json; print(json.dumps({'said': str(exc)}))",
            "RuntimeError: call reset()",
            json_out(lambda d: ("reset" in d["said"], d["said"] or "stepped on")),
            shown="python -c: env.step(...) after the episode was truncated",
        ),
        api_ok(
            s,
            "a NaN action",
            make + "import json\nenv.reset(seed=0)\n"
            "try:\n    out = env.step(np.full(4, np.nan, dtype=np.float32))\n"
            "    print(json.dumps({'obs_finite': bool(np.isfinite(out[0]).all()), "
            "'said': ''}))\n"
            "except ValueError as exc:\n"
            "    print(json.dumps({'obs_finite': True, 'said': str(exc)}))",
            "refused (ValueError) or a finite observation",
            json_out(lambda d: (d["obs_finite"], d["said"] or "observation stays finite")),
            shown="python -c: env.step(np.full(4, np.nan))",
        ),
        api_err(
            s,
            "env on a malformed scenario file",
            "from acord_bench.scenarios.env import PaintingEnv\nPaintingEnv('$S/s.toml')",
            "field 'placement.scale'",
            setup=scenario_file("scale = 1.0", "scale = nan"),
            writes=(),
        ),
    ]
