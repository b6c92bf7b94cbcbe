"""Writes stained_glass.png, the kt texture of data/scenes/stained_glass.toml: a 64 × 64
window of coloured panes (a ring of six hues around a pale centre) between dark lead lines.
Deterministic; run from anywhere: python data/textures/make_stained_glass.py"""

from pathlib import Path

import numpy as np
from PIL import Image

N = 64
HUES = [(235, 60, 50), (245, 170, 40), (240, 230, 70), (70, 200, 90), (60, 120, 235),
        (160, 70, 210)]


def stained_glass() -> np.ndarray:
    """(N, N, 3) uint8: panes by angle around the centre, a pale disc inside, lead lines 2
    texels wide along the pane borders and the window's edge."""
    y, x = np.mgrid[0:N, 0:N] + 0.5 - N / 2
    radius = np.hypot(x, y) / (N / 2)
    sector = ((np.arctan2(y, x) + np.pi) / (2 * np.pi) * len(HUES)).astype(int) % len(HUES)
    image = np.array(HUES, np.uint8)[sector]
    image[radius < 0.35] = (250, 245, 225)
    angle = (np.arctan2(y, x) + np.pi) / (2 * np.pi) * len(HUES)
    border = np.abs(angle - np.round(angle)) * (2 * np.pi / len(HUES)) * np.hypot(x, y) < 1.0
    lead = (border & (radius > 0.35)) | (np.abs(radius - 0.35) < 0.03) | (np.abs(x) > N / 2 - 2) \
        | (np.abs(y) > N / 2 - 2)
    image[lead] = (25, 22, 20)
    return image


if __name__ == "__main__":
    Image.fromarray(stained_glass()).save(Path(__file__).with_name("stained_glass.png"), optimize=True)
