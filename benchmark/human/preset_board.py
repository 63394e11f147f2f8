"""The preset board of a menu session: one example painting per preset, as the scripted
tracer paints it holding that preset, in a grid PNG the GUI shows beside the paper until the
person picks one (:func:`preset_examples`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def preset_examples(scenario: Any, options: Sequence[Any], out: Path, *, seed: int = 0) -> Path:
    """One example painting per preset (the scripted tracer holding it), as a 3 x 2 grid PNG
    with each preset's number and name in letters large enough to read on the GUI's board."""
    from PIL import Image, ImageDraw, ImageFont

    from acord_bench.controllers.tracer import TracerController
    from acord_bench.rollout import EpisodeSeeds, rollout
    from acord_bench.scenarios.env import PaintingEnv
    from acord_bench.scenarios.render import painting_image

    tiles = []
    env = PaintingEnv(scenario)
    try:
        for style in options:
            tracer = TracerController(press=style.press, pitch=style.pitch)
            rec = rollout(env, tracer, seeds=EpisodeSeeds(env=seed), record=False)
            assert rec.paint is not None and rec.template is not None
            tiles.append(
                Image.fromarray(painting_image(rec.paint, rec.template)).resize((260, 260))
            )
    finally:
        env.close()
    cols = 3
    rows = math.ceil(len(tiles) / cols)
    big, small = ImageFont.load_default(size=34), ImageFont.load_default(size=28)
    cell_w, cell_h, head, side = 250, 300, 78, 220
    grid = Image.new("RGB", (cols * cell_w, rows * cell_h), (255, 255, 255))
    draw = ImageDraw.Draw(grid)
    for i, (tile, style) in enumerate(zip(tiles, options)):
        x, y = (i % cols) * cell_w + 10, (i // cols) * cell_h + 4
        number = f"{i + 1}"
        draw.text((x, y), number, fill=(0, 0, 0), font=big)
        nx = x + draw.textlength(number + " ", font=big)
        size = 34  # the name as large as fits its cell, never cut
        while size > 16 and draw.textlength(
            style.name, font=ImageFont.load_default(size=size)
        ) > cell_w - 14 - (nx - x):
            size -= 2
        draw.text(
            (nx, y + (34 - size)),
            style.name,
            fill=(0, 0, 0),
            font=ImageFont.load_default(size=size),
        )
        draw.text(
            (x, y + 40),
            f"{style.press_mm:.1f} mm, {style.pitch_deg:.0f} deg",
            fill=(70, 70, 70),
            font=small,
        )
        grid.paste(tile.resize((side, side)), (x + (cell_w - 20 - side) // 2, y + head))
    out.parent.mkdir(parents=True, exist_ok=True)
    grid.save(out)
    return out


__all__ = ["preset_examples"]
