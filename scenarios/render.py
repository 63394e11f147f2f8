"""Pictures of paintings: the paper, the red template line and the paint over it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

PAPER = np.array([250, 248, 240], dtype=np.float32)
TEMPLATE_RED = np.array([220, 30, 30], dtype=np.float32)
INK = np.array([25, 45, 110], dtype=np.float32)


def painting_image(
    paint: np.ndarray, template: np.ndarray, *, ink_alpha: float = 0.8, upscale: int = 1
) -> np.ndarray:
    """An RGB uint8 image: paper, red template line, paint laid over it.

    The paint is slightly translucent so the red line shows where it was covered, the way
    one judges coverage by eye.
    """
    img = np.broadcast_to(PAPER, paint.shape + (3,)).copy()
    img[template] = TEMPLATE_RED
    img[paint] = (1 - ink_alpha) * img[paint] + ink_alpha * INK
    out = img.astype(np.uint8)
    if upscale > 1:
        out = out.repeat(upscale, axis=0).repeat(upscale, axis=1)
    return out


def save_png(image: np.ndarray, path: str | Path) -> Path:
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(path)
    return path
