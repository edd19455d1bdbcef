"""Helpers for checking that a picture file shows something."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

MIN_STD = 10.0  # grey levels: a blank or single-colour image has ~0
MIN_COLOURS = 8


def assert_picture(path, min_size=(300, 200)):
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        assert im.size[0] >= min_size[0] and im.size[1] >= min_size[1], im.size
        rgb = np.asarray(im.convert("RGB"), dtype=np.int64)
    assert rgb.std() > MIN_STD
    packed = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
    assert np.unique(packed).size >= MIN_COLOURS


@pytest.fixture
def picture():
    return assert_picture
