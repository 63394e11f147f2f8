from __future__ import annotations

import math
import re
import shutil
import subprocess
from dataclasses import replace
from functools import cache
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlparse

import numpy as np
import pytest
from PIL import Image
from scipy.ndimage import binary_dilation

from acord_bench.metrics import SHOWN as METRICS
from acord_bench.reports.html import aligned_density, write_report
from acord_bench.scoring import best_alignment, coverage
from acord_bench.store import EpisodeRow, StoredTemplate, pack_raster

CHROMIUM = "/usr/bin/chromium"
RED_MIN = 150  # the template red, blended or not, has R above this and G, B far below


@cache
def stored_template(scenario: str) -> StoredTemplate:
    from acord_bench.scenarios.env import PaintingEnv

    env = PaintingEnv(scenario, paint=False)
    try:
        return StoredTemplate.make(
            scenario, {"name": scenario}, env.template, env.canvas.resolution
        )
    finally:
        env.close()


def template(scenario: str) -> np.ndarray:
    return stored_template(scenario).raster()


def templates() -> dict[str, StoredTemplate]:
    return {t.digest: t for t in map(stored_template, ("heart", "house"))}


def _row(
    controller: str,
    scenario: str,
    user: str,
    seed: int,
    paint: np.ndarray | None,
    *,
    error: str | None = None,
    input_kind: str = "sliders",
) -> EpisodeRow:
    key = f"{controller}|{scenario}|{user}|{seed}|test"
    if error is not None:
        return EpisodeRow(
            key, controller, scenario, user, seed, "error", error, {}, {}, {}, "1", None
        )
    assert paint is not None
    tpl = template(scenario)
    alignment = best_alignment(paint, tpl)
    success = bool(paint.any())
    rng = np.random.default_rng([seed, sum(map(ord, controller))])
    scores = {
        "coverage": coverage(paint, tpl),
        "consistency": alignment.consistency,
        "success": success,
        "failure": None if success else "timeout",
        "intent_error": float(rng.uniform(0.05, 0.3)),
        "effort": float(rng.uniform(1, 5)),
        "style_range": float(rng.uniform(0.2, 0.8)),
        "alignment_shift_mm": [1000 * s for s in alignment.shift_m],
        "alignment_angle_deg": alignment.angle_deg,
    }
    return EpisodeRow(
        key,
        controller,
        scenario,
        user,
        seed,
        "ok",
        scores["failure"],
        scores,
        {
            "paint_shape": list(paint.shape),
            "input_kind": input_kind,
            "template_digest": stored_template(scenario).digest,
        },
        {"acord-bench": "test"},
        "1",
        pack_raster(paint),
    )


def _rows() -> list[EpisodeRow]:
    """Two fake controllers on heart and house: 'steady' paints the shape with small
    constant offsets, 'wobbly' larger offsets, one empty painting and one error row; and
    'autonomous', which takes no input (input kind none) and paints the line exactly."""
    rows = []
    for scenario in ("heart", "house"):
        thick = np.asarray(binary_dilation(template(scenario), iterations=2), dtype=bool)
        for u, user in enumerate(("careful", "noisy")):
            for seed in (0, 1):
                rows.append(
                    _row(
                        "steady",
                        scenario,
                        user,
                        seed,
                        np.roll(thick, (seed + u, -seed), axis=(0, 1)),
                    )
                )
                rows.append(_row("autonomous", scenario, user, seed, thick, input_kind="none"))
                if scenario == "heart" and user == "noisy" and seed == 0:
                    rows.append(
                        _row(
                            "wobbly",
                            scenario,
                            user,
                            seed,
                            None,
                            error="RuntimeError: boom in the plug-in",
                        )
                    )
                elif scenario == "house" and user == "noisy" and seed == 0:
                    rows.append(_row("wobbly", scenario, user, seed, np.zeros_like(thick)))
                else:
                    shifted = np.roll(thick, (8 * (seed + 1), 5 - 9 * u), axis=(0, 1))
                    # Part of the shape only, so the heatmap's density varies.
                    shifted[: shifted.shape[0] // 2 + 20 * u] = False
                    rows.append(
                        _row(
                            "wobbly",
                            scenario,
                            user,
                            seed,
                            shifted | (template(scenario) if seed else False),
                        )
                    )
    return rows


class _Links(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.srcs: list[str] = []
        self.hrefs: list[str] = []
        self.ids: set[str] = set()

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            if value is None:
                continue
            if name == "src":
                self.srcs.append(value)
            elif name == "href":
                self.hrefs.append(value)
            elif name == "id":
                self.ids.add(value)


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sweep")
    return write_report(
        _rows(),
        out,
        title="Test leaderboard",
        provenance=[
            "- acord-bench `0.1.0`, git `abc123`",
            "seeds 0, 1",
            "command: `acord-bench run --seeds 2`",
        ],
        templates=templates(),
    )


def test_aligned_density_layers_offset_copies_onto_the_template() -> None:
    tpl = template("heart")
    copies = [np.roll(tpl, shift, axis=(0, 1)) for shift in ((0, 0), (4, -3), (-5, 2))]
    density, scores = aligned_density(copies, tpl, resolution=0.0005)
    assert scores == [1.0, 1.0, 1.0]
    assert density.max() == pytest.approx(1.0)
    assert density[tpl].mean() == pytest.approx(1.0)
    assert density[~tpl].sum() == 0
    empty, scores = aligned_density([np.zeros_like(tpl)], tpl, resolution=0.0005)
    assert scores == [0.0] and not empty.any()


def test_report_files_and_local_links(report: Path) -> None:
    assert report.name == "index.html" and report.parent.name == "report"
    text = report.read_text(encoding="utf-8")
    assert "http://" not in text and "https://" not in text
    links = _Links()
    links.feed(text)
    assert links.srcs, "the report shows no images"
    for ref in links.srcs + links.hrefs:
        if ref.startswith("#"):
            assert ref[1:] in links.ids, f"anchor {ref} has no target"
            continue
        parsed = urlparse(ref)
        assert not parsed.scheme and not parsed.netloc and not ref.startswith("/"), ref
        assert (report.parent / unquote(parsed.path)).is_file(), f"{ref} does not exist"
    img = report.parent / "img"
    names = {p.name for p in img.glob("*.png")}
    # The rows score these; every other shown metric is missing for all controllers alike
    # (n/a everywhere), so it is neither plotted nor a column, and the page says so.
    scored = {"success", "coverage", "consistency", "intent_error", "style_range"}
    assert {f"bars_{m}.png" for m in scored} | {"pareto.png"} <= names
    assert not {f"bars_{m.name}.png" for m in METRICS if m.name not in scored} & names
    assert "Not shown, charted or ranked: " in text and "path ratio (n/a)" in text
    heat = sorted(n for n in names if n.startswith("heat_") and n != "heat_scale.png")
    gallery = sorted(n for n in names if n.startswith("paint_"))
    assert len(heat) == 6  # 3 controllers x 2 scenarios
    assert len(gallery) == 12  # x 2 users, one painting each
    assert {f"img/{n}" for n in names} == set(links.srcs), "every picture is on the page"
    for path in img.glob("*.png"):
        assert path.stat().st_size < 120_000, f"{path.name} is not compact"
    for name in heat:
        pixels = np.asarray(Image.open(img / name).convert("RGB")).astype(int)
        red = (pixels[..., 0] > RED_MIN) & (pixels[..., 0] - pixels[..., 1:].max(-1) > 90)
        assert red.sum() > 200, f"{name} lacks the red template line"
        assert max(Image.open(img / name).size) <= 300
    # The error row is listed with its reason; the empty painting's task failure is shown.
    assert "RuntimeError: boom in the plug-in" in text
    assert "timeout" in text
    assert "command: <code>acord-bench run --seeds 2</code>" in text
    assert text.count('class="best"') >= len(scored)
    # The controller that takes no input is a reference row, never ranked nor best.
    refs = re.findall(r'<tr class="reference">.*?</tr>', text)
    assert len(refs) == 3  # overall, heart, house
    for ref in refs:
        assert "autonomous" in ref and ">reference<" in ref and 'class="best"' not in ref


def test_report_rewrite_drops_stale_pictures(tmp_path: Path) -> None:
    rows = _rows()
    write_report(rows, tmp_path, title="t", provenance=[], templates=templates())
    write_report(
        [r for r in rows if r.controller == "steady"],
        tmp_path,
        title="t",
        provenance=[],
        templates=templates(),
    )
    names = [p.name for p in (tmp_path / "report" / "img").glob("*.png")]
    assert names and not any("wobbly" in n for n in names)


def test_report_renders_in_headless_chromium(report: Path, tmp_path: Path) -> None:
    if shutil.which(CHROMIUM) is None:
        pytest.fail(
            f"{CHROMIUM} not found: the report's render test needs Chromium; install "
            "it with `apt-get install -y chromium` (Debian's package)"
        )
    shot = tmp_path / "shot.png"
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--window-size=1280,2000",
        f"--screenshot={shot}",
        report.resolve().as_uri(),
    ]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    except subprocess.TimeoutExpired:
        pytest.fail("headless Chromium did not finish within 120 s")
    assert shot.is_file(), f"no screenshot; chromium said:\n{proc.stderr[-2000:]}"
    pixels = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert pixels.shape[:2] == (2000, 1280)
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    colourful = (pixels.max(-1) - pixels.min(-1)) > 40
    # Only the PNGs bring many saturated colours: the page's own CSS has a handful.
    distinct = np.unique(pixels[colourful].reshape(-1, 3), axis=0)
    assert len(distinct) > 200, f"only {len(distinct)} distinct colours: images missing?"
    red = (r > RED_MIN) & (r - np.maximum(g, b) > 90)
    assert red.sum() > 1000, "the red template line is not visible"
    # The leaderboard sits at the top: dark text pixels there, and the top band is far
    # from uniform, unlike a blank or error page.
    top = pixels[:600]
    text_px = (top.max(-1) < 90).sum()
    assert text_px > 2000, f"only {text_px} text pixels where the table should be"
    bands = [pixels[y : y + 100].std() for y in range(0, 2000, 100)]
    assert sum(s > 10 for s in bands) >= 10, f"mostly blank page: band std {bands}"


class _Text(HTMLParser):
    """The page as the browser reads it: its tags and its text (entities decoded)."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data: str) -> None:
        self.text.append(data)


def test_names_reach_the_page_as_text_never_as_markup(tmp_path: Path) -> None:
    # Names come from plug-ins and data files: whatever they hold, the page shows them as
    # written and never runs them (the template escapes every name).
    evil = '<script>alert("x")</script>'
    user = "o'brien & <i>co</i>"
    rows = [
        replace(
            r,
            controller=evil if r.controller == "steady" else r.controller,
            user=user if r.user == "noisy" else r.user,
            failure=(r.failure and f"{r.failure} <b>not bold</b>"),
        )
        for r in _rows()
        if r.controller != "autonomous"
    ]
    page = write_report(
        rows,
        tmp_path,
        title="A <title> & more",
        templates=templates(),
        provenance=["- `<code>` & <em>x</em>"],
        links=[('"other" <p>', "../b&c/report/index.html")],
    )
    parsed = _Text()
    parsed.feed(page.read_text(encoding="utf-8"))
    tags = {tag for tag, _ in parsed.tags}
    assert not tags & {"script", "i", "em", "b"}, tags
    text = "".join(parsed.text)
    assert evil in text and user in text and "A <title> & more" in text
    assert '"other" <p>' in text
    assert "boom in the plug-in <b>not bold</b>" in text
    # markdown code spans in provenance lines become <code>, their text escaped
    assert "<code>" in text and "& <em>x</em>" in text
    assert ("a", {"href": "../b&c/report/index.html"}) in parsed.tags
    alts = [a["alt"] for tag, a in parsed.tags if tag == "img"]
    assert f"{evil} on heart, user {user}" in alts


def test_aligned_density_replays_recorded_alignments_and_checks_them(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import acord_bench.scoring as scoring

    tpl = template("house")
    paint = np.roll(np.asarray(binary_dilation(tpl), dtype=bool), (5, -4), axis=(0, 1))
    found = best_alignment(paint, tpl)
    expected, _ = aligned_density([paint], tpl, resolution=0.0005)
    searches = []
    real = scoring.best_alignment
    monkeypatch.setattr(
        scoring, "best_alignment", lambda *a, **k: searches.append(1) or real(*a, **k)
    )
    density, scores = aligned_density([paint], tpl, resolution=0.0005, recorded=[found])
    assert not searches and scores == [found.consistency]
    np.testing.assert_array_equal(density, expected)
    # A record that does not reproduce its score on this template is searched again.
    stale = scoring.Alignment((0, 0), 0.0, found.consistency, 0.0, found.center_px)
    density, scores = aligned_density([paint], tpl, resolution=0.0005, recorded=[stale])
    assert searches == [1] and scores == [found.consistency]
    np.testing.assert_array_equal(density, expected)


def test_report_of_a_scenario_file_draws_from_the_store_without_a_world(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from acord_bench.sweep.leaderboard_run import run_leaderboard

    # a name of its own: a file named like a built-in, with other points, shows as star#<hash>
    star = tmp_path / "mystar.toml"
    star.write_text(
        '[scenario]\nname = "mystar"\n\n[shape]\nclosed = true\npoints_mm = [[0, 30], [9, 10], '
        "[29, 9], [12, -4], [17, -24], [0, -12], [-17, -24], [-12, -4], [-29, 9], [-9, 10]]\n",
        encoding="utf-8",
    )
    out = tmp_path / "lb"
    run_leaderboard(
        out=out,
        controllers=["tracer"],
        scenarios=[str(star)],
        users=["steady"],
        seeds=[0],
        workers=1,
        report=False,
        progress=False,
        quiet=True,
    )
    import acord_bench.scenarios.env as env_module

    def no_world(*args: object, **kwargs: object) -> None:
        raise AssertionError("the report built a PyBullet world")

    monkeypatch.setattr(env_module.PaintingEnv, "__init__", no_world)
    run_leaderboard(
        out=out,
        controllers=["tracer"],
        scenarios=[str(star)],
        users=["steady"],
        seeds=[0],
        workers=1,
        report=True,
        progress=False,
        quiet=True,
    )
    text = (out / "report" / "index.html").read_text(encoding="utf-8")
    assert "no template" not in text
    assert (out / "report" / "img" / "heat_tracer_mystar.png").is_file()
    assert list((out / "report" / "img").glob("paint_tracer_mystar_*.png"))


def test_two_files_of_one_name_are_told_apart_and_the_page_says_which_is_which(tmp_path):
    """Two scenario files that share a name get labels with a content hash in every table;
    the leaderboard page says which file each label is (it gave hashes no reader could map)."""
    from acord_bench.sweep.leaderboard_run import run_leaderboard

    files = []
    for folder, size in (("a", 30), ("b", 40)):
        (tmp_path / folder).mkdir()
        path = tmp_path / folder / "twin.toml"
        path.write_text(
            f'[scenario]\nname = "twin"\n[shape]\nclosed = true\npoints_mm = [[0, 0], '
            f"[{size}, 0], [{size}, {size}], [0, {size}]]\n",
            encoding="utf-8",
        )
        files.append(str(path))
    out = tmp_path / "lb"
    result = run_leaderboard(
        out=out,
        controllers=["tracer"],
        scenarios=files,
        users=["steady"],
        seeds=[0],
        workers=1,
        report=False,
        progress=False,
        quiet=True,
    )
    labels = sorted({r.scenario for r in result["rows"]})
    assert len(labels) == 2 and all(label.startswith("twin#") for label in labels)
    page = (out / "leaderboard.md").read_text(encoding="utf-8")
    said = {label: spec for spec in files for label in labels if f"`{label}` is `{spec}`" in page}
    assert sorted(said) == labels and sorted(said.values()) == sorted(files)
    # the right way round: each label is said of the file its jobs ran
    from acord_bench.sweep.engine import plan

    assert said == {j.scenario_label: j.scenario for j in plan(["tracer"], files, ["steady"], [0])}
    assert "user `" not in page  # a user with no twin shows as typed, with nothing to say


def test_a_scenario_named_all_is_not_read_as_the_overall_row(tmp_path):
    """The tables key a controller's overall row ``all`` beside its scenarios' names: a
    scenario file named ``all`` was merged into it (its episodes counted twice overall, its
    own section gone). It is labelled by its content, as a name clash is."""
    from acord_bench.reports.leaderboard import summarise
    from acord_bench.sweep.leaderboard_run import run_leaderboard

    path = tmp_path / "all.toml"
    path.write_text(
        '[scenario]\nname = "all"\n[shape]\nclosed = true\n'
        "points_mm = [[0, 40], [35, -20], [-35, -20]]\n",
        encoding="utf-8",
    )
    out = tmp_path / "lb"
    result = run_leaderboard(
        out=out,
        controllers=["tracer"],
        scenarios=[str(path), "heart"],
        users=["steady"],
        seeds=[0],
        workers=1,
        report=False,
        progress=False,
        quiet=True,
    )
    rows = result["rows"]
    label = next(r.scenario for r in rows if r.scenario != "heart")
    assert label.startswith("all#")
    table = summarise(rows)
    assert table[("tracer", "all")].episodes == 2  # each episode once
    assert table[("tracer", label)].episodes == 1
    page = (out / "leaderboard.md").read_text(encoding="utf-8")
    assert f"### {label}" in page and f"`{label}` is `{path}`" in page


def test_a_protocol_file_named_like_a_built_in_is_never_averaged_with_it(tmp_path):
    """A protocol file named ``paper`` that paints at another speed ran as ``paper`` too, its
    episodes averaged with the built-in's in one section. It is labelled by its content, as
    scenarios and users are; a copy of the built-in is refused as the same protocol twice."""
    from acord_bench.sweep.engine import plan
    from acord_bench.sweep.leaderboard_run import run_leaderboard

    faster = tmp_path / "paper.toml"
    faster.write_text(
        '[protocol]\nname = "paper"\ndescription = "faster"\nxy = "reference"\n'
        "reference_speed_mm_s = 80.0\nsettle_s = 1.0\n",
        encoding="utf-8",
    )
    builtin, other = plan(["tracer"], ["heart"], ["steady"], [0], protocols=["paper", faster])
    assert builtin.protocol_name == "paper" and builtin.key.startswith("paper|")
    assert other.protocol_name.startswith("paper#") and other.key.startswith(other.protocol_name)
    result = run_leaderboard(
        out=tmp_path / "lb",
        controllers=["tracer"],
        scenarios=["heart"],
        users=["steady"],
        seeds=[0],
        protocols=["paper", str(faster)],
        workers=1,
        report=False,
        progress=False,
        quiet=True,
    )
    assert sorted(r.protocol for r in result["rows"]) == ["paper", other.protocol_name]
    page = (tmp_path / "lb" / "leaderboard.md").read_text(encoding="utf-8")
    assert f"## Protocol `{other.protocol_name}`" in page
    assert f"protocol `{other.protocol_name}` is `{faster}`" in page


# ---- what the leaderboard ranks -------------------------------------------------------------


def test_pareto_layers_are_fronts_not_one_sort() -> None:
    from acord_bench.reports.ranking import pareto_layers

    # (intent error: lower is better, consistency: higher is better)
    points = {
        "a": (0.10, 0.990),
        "b": (0.20, 0.999),
        "c": (0.20, 0.980),
        "d": (0.30, 0.970),
        "e": (math.nan, 0.999),
    }
    layers = pareto_layers(points, (False, True))
    assert layers == {"a": 1, "b": 1, "c": 2, "d": 3}  # e has no control score: no layer
    assert pareto_layers({"x": (0.1, 0.9), "y": (0.1, 0.9)}, (False, True)) == {"x": 1, "y": 1}


def test_references_and_metrics_equal_for_all_come_from_the_rows() -> None:
    from acord_bench.reports.leaderboard import (
        equal_for_all,
        ranking,
        reference_controllers,
        summarise,
    )

    def row(c: str, seed: int, kind: str, consistency: float, intent: float) -> EpisodeRow:
        scores = {
            "success": True,
            "coverage": 0.9,
            "consistency": consistency,
            "intent_error": intent,
            "centreline_error_mm": 1.0,
            "time_s": 12.5,
        }
        return EpisodeRow(
            f"{c}{seed}",
            c,
            "heart",
            "u",
            seed,
            "ok",
            None,
            scores,
            {"input_kind": kind},
            {},
            "1",
            None,
        )

    rows = [row("zeta", s, "sliders", 0.99, 0.10) for s in (0, 1)]
    rows += [row("alpha", s, "joystick", 0.98, 0.20) for s in (0, 1)]
    rows += [row("auto", s, "none", 0.999, 0.30) for s in (0, 1)]  # best consistency
    table = summarise(rows)
    assert reference_controllers(rows) == {"auto"}
    equal = equal_for_all(table)
    assert equal["success"] == "1.000" and equal["coverage"] == "0.900"
    assert "time_s" in equal and "consistency" not in equal
    order = ranking(table, rows)
    # zeta dominates alpha; the reference, best on consistency, is listed last and unranked
    assert order.order == ["zeta", "alpha", "auto"] and order.layers == {"zeta": 1, "alpha": 2}
    assert order.layer_text("auto") == "reference (no input)"
    assert "success" not in {m.name for m in order.metrics}


def test_a_path_ratio_is_best_at_one_not_at_its_lowest() -> None:
    """A path shorter than the shape skipped part of it: the board's best path ratio is the
    one closest to 1 (the lowest, a controller that skipped a third, used to be bold), and
    the glossary says so."""
    from acord_bench.metrics import BY_NAME
    from acord_bench.reports.html_page import _board
    from acord_bench.reports.leaderboard import summarise

    def row(c: str, seed: int, ratio: float, intent: float) -> EpisodeRow:
        scores = {"success": True, "consistency": 0.9, "intent_error": intent}
        scores |= {"centreline_error_mm": 1.0, "path_ratio": ratio}
        return EpisodeRow(
            f"{c}{seed}", c, "heart", "u", seed, "ok", None, scores,
            {"input_kind": "sliders"}, {}, "1", None,
        )  # fmt: skip

    rows = [row("skips", s, 0.66, 0.1) for s in (0, 1)]
    rows += [row("wanders", s, 1.4, 0.3) for s in (0, 1)]
    rows += [row("traces", s, 1.02, 0.2) for s in (0, 1)]
    board = _board(summarise(rows), "all", rows)
    column = [m.name for m in board.metrics].index("path_ratio")
    bold = [r.controller for r in board.rows if r.cells[column].best]
    assert bold == ["traces"]
    ratio = BY_NAME["path_ratio"]
    assert (ratio.better, ratio.arrow) == ("closest to 1 is best", "→1")
    assert BY_NAME["consistency"].better == "higher is better"


@pytest.mark.parametrize(
    "means, share, inside",
    [
        ([0.985, 0.99, 0.999], True, (0.97, 1.01)),
        ([0.2, 0.5], True, (-0.1, 1.1)),
        ([1.0, 3.0], False, (0.0, 4.0)),
    ],
)
def test_axes_are_zoomed_to_the_data(
    means: list[float], share: bool, inside: tuple[float, float]
) -> None:
    from acord_bench.reports.html_pictures import zoomed_limits

    lo, hi = zoomed_limits(means, means, means, share=share)
    assert inside[0] <= lo < min(means) and max(means) < hi <= inside[1]
    # an interval far wider than the data does not flatten it
    wide = zoomed_limits([m - 10 for m in means], [m + 10 for m in means], means, share=share)
    assert wide[1] - wide[0] <= 6 * (max(means) - min(means)) + 1e-9


def test_run_prints_the_leaderboard_table_and_points_to_the_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from acord_bench.sweep.leaderboard_run import run_leaderboard

    out = tmp_path / "lb"
    run_leaderboard(
        out=out,
        controllers=["tracer", "shared_autonomy", "library"],
        scenarios=["heart"],
        users=["steady"],
        seeds=[0, 1],
        workers=1,
        progress=False,
    )
    printed = capsys.readouterr().out
    lines = printed.strip().splitlines()
    assert len(lines) < 15, printed  # the overall table, the note, where the files are
    assert "| controller | episodes | Pareto layer |" in printed
    assert "| *tracer* | 2 | reference (no input) |" in printed
    assert "Paired" not in printed and "BF10" not in printed
    assert "Not shown, charted or ranked: success (1.000)" in printed
    assert str(out / "leaderboard.md") in printed and "acord-bench export" in printed
    assert (out / "pareto_paper.png").is_file() and (out / "report/img/pareto.png").is_file()
    md = (out / "leaderboard.md").read_text(encoding="utf-8")
    assert "![control against task reliability" in md and "Sorted by consistency" not in md


def test_every_painting_gets_its_own_picture_when_joined_names_coincide(tmp_path: Path) -> None:
    """Names joined with '_' can spell the same file name (user ``a_b`` on scenario ``s``,
    user ``b`` on scenario ``s_a``): each condition still shows its own painting."""
    heart = np.asarray(binary_dilation(template("heart"), iterations=2), dtype=bool)
    house = np.asarray(binary_dilation(template("house"), iterations=2), dtype=bool)
    tied = [("heart", "x_a_b", heart), ("heart_x", "a_b", heart), ("house", "x", house)]
    rows = []
    for scenario, user, paint in tied:
        row = _row("c", scenario[:5], user, 0, paint)
        rows.append(replace(row, scenario=scenario, key=f"c|{scenario}|{user}|0|test"))
    page = write_report(rows, tmp_path, title="t", provenance=[], templates=templates())
    parsed = _Links()
    parsed.feed(page.read_text(encoding="utf-8"))
    paints = [src for src in parsed.srcs if "/paint_" in src]
    assert len(paints) == len(set(paints)) == 3, paints
    assert len(list((tmp_path / "report" / "img").glob("paint_*.png"))) == 3
    # and the same names every time
    again = write_report(
        list(reversed(rows)), tmp_path, title="t", provenance=[], templates=templates()
    )
    parsed_again = _Links()
    parsed_again.feed(again.read_text(encoding="utf-8"))
    assert sorted(s for s in parsed_again.srcs if "/paint_" in s) == sorted(paints)


def test_a_leaderboard_of_controllers_equal_on_every_metric_is_a_well_formed_table() -> None:
    """Two controllers that paint alike tie on every metric, so no metric column is shown:
    the header, its rule and each row still have the same cells (it had an empty header
    cell over a rule of three)."""
    from acord_bench.reports.leaderboard import _markdown_table, summarise

    alike = [r for r in _rows() if r.controller == "autonomous"]
    alike += [replace(r, controller="twin", key=r.key.replace("autonomous", "twin")) for r in alike]
    lines = _markdown_table(summarise(alike), "all", alike)
    counts = {line.count("|") for line in lines}
    assert len(counts) == 1 and len(lines) == 4, lines
    assert lines[1] == "|---|---|---|"
