"""``acord-bench scene-report``: the scene's showcase matrix, measured and written down.

Traces heart and house at light and heavy press, upright and tilted, with bristle drag on and
off; writes every painting, a contact sheet, the scores table and the scene's speed into a
markdown file, with the machine and the command that made it.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

LIGHT_MM, HEAVY_MM = 2.0, 8.0
UPRIGHT_DEG, TILTED_DEG = 0.0, 30.0


def run_matrix(
    out: Path, *, seed: int = 0, scenarios: tuple[str, ...] = ("heart", "house")
) -> list[dict[str, Any]]:
    from tqdm.auto import tqdm

    from acord_bench.evaluation.trace import trace

    cases = [
        (s, h, p, d)
        for s in scenarios
        for h in (LIGHT_MM, HEAVY_MM)
        for p in (UPRIGHT_DEG, TILTED_DEG)
        for d in (True, False)
    ]
    rows = []
    for scenario, height, pitch, drag in tqdm(cases, desc="scene matrix"):
        name = f"{scenario}_h{height:g}_p{pitch:g}_{'drag' if drag else 'nodrag'}"
        result = trace(
            scenario,
            press=height / 1000,
            pitch=math.radians(pitch),
            seed=seed,
            drag=drag,
            out=out / name,
        )
        result["picture"] = f"{out.name}/{name}/painting.png"
        rows.append(result)
    return rows


def contact_sheet(out: Path, rows: list[dict[str, Any]], path: Path) -> Path:
    """All paintings of the matrix in one image, labelled."""
    from PIL import Image, ImageDraw

    tiles = []
    for r in rows:
        img = Image.open(out.parent / r["picture"]).convert("RGB")
        img = img.crop((60, 60, img.width - 60, img.height - 60)).resize((260, 260))
        draw = ImageDraw.Draw(img)
        label = (
            f"{r['scenario']} {r['style']['press_mm']:g}mm {r['style']['pitch_deg']:g}deg "
            f"{'drag' if r['drag'] else 'no drag'}"
        )
        draw.text((4, 4), label, fill=(0, 0, 0))
        draw.text((4, 244), f"cov {r['coverage']:.2f}  cons {r['consistency']:.2f}", fill=(0, 0, 0))
        tiles.append(img)
    cols = 4
    rows_n = math.ceil(len(tiles) / cols)
    sheet = Image.new("RGB", (cols * 260, rows_n * 260), "white")
    for i, tile in enumerate(tiles):
        sheet.paste(tile, ((i % cols) * 260, (i // cols) * 260))
    path.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(path)
    return path


def write_report(
    md_path: Path,
    rows: list[dict[str, Any]],
    speed: dict[str, Any] | None,
    sheet: Path | None,
    command: str,
) -> None:
    lines = [
        "# The painting scene: paintings, scores and speed",
        "",
        f"Made by `{command}` on {_machine()}.",
        "",
        "The scripted tracer follows each shape at 40 mm/s holding one style. *Light* presses",
        f"the tuft {LIGHT_MM:g} mm into the paper, *heavy* {HEAVY_MM:g} mm; *tilted* leans the",
        f"brush {TILTED_DEG:g} degrees about its tip. Coverage is the share of the red line",
        "under paint; consistency the same after the best rigid alignment within 6 mm and 6",
        "degrees (the shift and rotation it needed are listed).",
        "",
    ]
    if sheet is not None:
        lines += [f"![all paintings]({sheet.name})", ""]
    lines += [
        "| scenario | height mm | pitch deg | drag | success | coverage | consistency "
        "| cons - cov | shift mm | angle deg | steps | picture |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        shift = np.hypot(*r["alignment"]["shift_mm"])
        lines.append(
            f"| {r['scenario']} | {r['style']['press_mm']:g} | {r['style']['pitch_deg']:g} "
            f"| {'on' if r['drag'] else 'off'} | {r['success']} | {r['coverage']:.3f} "
            f"| {r['consistency']:.3f} | {r['consistency'] - r['coverage']:+.3f} "
            f"| {shift:.1f} | {r['alignment']['angle_deg']:.1f} | {r['steps']} "
            f"| [png]({r['picture']}) |"
        )
    lines.append("")
    if speed is not None:
        lines += [
            "## Speed",
            "",
            f"`acord-bench speed --scenario {speed['scenario']} --steps {speed['steps']}` "
            "(median of 3 runs, the tracer driving, resets included):",
            "",
            "| measure | value |",
            "|---|---|",
            f"| env control steps/s, painting | {speed['steps_per_s_painting']:.0f} "
            f"({speed['ms_per_step_painting']:.3f} ms/step) |",
            f"| env control steps/s, painting off | {speed['steps_per_s_no_paint']:.0f} "
            f"({speed['ms_per_step_no_paint']:.3f} ms/step) |",
            f"| cost of painting per step | "
            f"{speed['ms_per_step_painting'] - speed['ms_per_step_no_paint']:.3f} ms |",
            f"| consistency score ({speed['canvas_px'][0]}x{speed['canvas_px'][1]} px) | "
            f"{speed['ms_per_consistency']:.1f} ms |",
            "",
        ]
    md_path.write_text("\n".join(lines), encoding="utf-8")


def _machine() -> str:
    from acord_bench.provenance import describe_machine

    return describe_machine()


def main_report(out_md: Path, *, with_speed: bool = True) -> Path:
    from acord_bench.evaluation.speed import measure_scene_speed

    pictures = out_md.parent / out_md.stem
    rows = run_matrix(pictures)
    sheet = contact_sheet(pictures, rows, out_md.parent / f"{out_md.stem}_paintings.png")
    speed = measure_scene_speed("heart") if with_speed else None
    command = (
        "acord-bench " + " ".join(sys.argv[1:])
        if sys.argv[0].endswith("acord-bench")
        else f"acord-bench scene-report --out {out_md}"
    )
    write_report(out_md, rows, speed, sheet, command)
    return out_md
