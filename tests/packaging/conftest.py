"""Fixtures of the packaging tests (helpers are in packaging_helpers.py)."""

from __future__ import annotations

import os

import pytest
from packaging_helpers import load_script

os.environ.setdefault("QT_QPA_PLATFORM", "xcb")  # as tests/gui: Xvfb through pytest-xvfb


@pytest.fixture
def launcher():
    return load_script("savo_launcher")
