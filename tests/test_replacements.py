"""Where a hand-written replacement was removed in favour of the library (benchmarks/README.md,
"Hand-written replacements"): the library's output is what the replacement wrote."""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

from invpend.plotting import renderer


def test_png_files_are_pils_with_savefigs_metadata():
    """_png_file (PIL now): the pixels exactly, RGB where opaque, RGBA otherwise, the resolution and Software text."""
    rng = np.random.default_rng(0)
    rgba = rng.integers(0, 256, (37, 53, 4), dtype=np.uint8)
    rgba[..., 3] = 255
    img = Image.open(io.BytesIO(renderer._png_file(rgba, 110)))
    assert img.mode == "RGB" and img.size == (53, 37)
    np.testing.assert_array_equal(np.asarray(img), rgba[..., :3])
    assert round(img.info["dpi"][0]) == 110 and img.info["Software"].startswith("Matplotlib version")
    rgba[0, 0, 3] = 7
    img = Image.open(io.BytesIO(renderer._png_file(rgba, 72)))
    assert img.mode == "RGBA"
    np.testing.assert_array_equal(np.asarray(img), rgba)
