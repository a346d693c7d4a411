"""Shared fixtures: small analytic tissues and the location of ../shared/data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from savo_gui.core.tissue import GREY, WHITE, Tissue

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = (REPO / ".." / "shared" / "data").resolve()


def shared_data(*parts) -> Path:
    p = SHARED_DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"shared data not found at {p} (expected ../shared/data beside the repo)")
    return p


@pytest.fixture
def small_tissue() -> Tissue:
    """A 4 mm grid holding a grey-shelled white ellipsoid, off-origin affine."""
    shape = (11, 13, 10)
    idx = np.indices(shape).astype(float)
    c = (np.asarray(shape) - 1) / 2
    rho = np.sqrt(sum(((idx[a] - c[a]) / (c[a] - 0.2)) ** 2 for a in range(3)))
    labels = np.zeros(shape, np.int8)
    labels[rho <= 1.0] = GREY
    labels[rho <= 0.6] = WHITE
    aff = np.diag([4.0, 4.0, 4.0, 1.0])
    aff[:3, 3] = (-30.0, -26.0, -20.0)
    return Tissue(labels, aff, name="small ellipsoid")


@pytest.fixture
def oblique_tissue(small_tissue) -> Tissue:
    """The same labels on a rotated, anisotropic grid."""
    th = 0.3
    rot = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
    aff = np.eye(4)
    aff[:3, :3] = rot @ np.diag([4.0, 3.5, 4.5])
    aff[:3, 3] = (-25.0, -30.0, -20.0)
    return Tissue(small_tissue.labels, aff, name="oblique ellipsoid")
