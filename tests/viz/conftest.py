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
        rgb = np.asarray(im.convert("RGB"), dtype=float)
    assert rgb.std() > MIN_STD
    assert len(np.unique(rgb.reshape(-1, 3), axis=0)) >= MIN_COLOURS


@pytest.fixture
def picture():
    return assert_picture
