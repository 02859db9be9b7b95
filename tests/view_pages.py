"""What the view tests read of a written page (studies.view)."""

import json
from pathlib import Path
from typing import Any

import numpy as np


def page_data(page: Path) -> dict[str, Any]:
    """The player data embedded in ``page``."""
    text = page.read_text().split('<script id="spacebed-data" type="application/json">', 1)[1]
    data: dict[str, Any] = json.loads(text[:text.index("</script>")])
    return data


def orange_pixels(image: np.ndarray) -> np.ndarray:
    """Pixels of the links' orange (any shade), (H, W) bool, from an RGB(A) image with values in [0, 1]."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return (r - b > 0.3) & (g > 0.3 * r) & (g < 0.75 * r) & (b < g)
