"""Synthetic volumes for the io tests (imported by the test modules)."""

from __future__ import annotations

import numpy as np


def oblique_affine(rng, voxel_mm=(1.2, 0.9, 2.5), max_angle_deg=30.0, shear=0.0):
    """A random rotation x scaling (+ optional shear) + offset, voxel -> world."""
    ang = np.radians(rng.uniform(-max_angle_deg, max_angle_deg, 3))
    cx, cy, cz = np.cos(ang)
    sx, sy, sz = np.sin(ang)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    m = rz @ ry @ rx @ np.diag(voxel_mm)
    if shear:
        m = m @ np.array([[1, shear, 0], [0, 1, 0], [0, 0, 1]])
    a = np.eye(4)
    a[:3, :3] = m
    a[:3, 3] = rng.uniform(-100, 100, 3)
    return a


def two_class_labels(shape=(30, 32, 28), voxel_mm=2.0):
    """A grey shell over a white core (ellipsoid), 0/1/2, with an RAS affine centred at 0."""
    idx = np.indices(shape, dtype=np.float64)
    c = (np.asarray(shape, dtype=np.float64) - 1) / 2
    r = np.sqrt(sum(((idx[i] - c[i]) / (0.42 * shape[i])) ** 2 for i in range(3)))
    lab = np.zeros(shape, np.uint8)
    lab[r <= 1.0] = 1
    lab[r <= 0.7] = 2
    aff = np.diag([voxel_mm, voxel_mm, voxel_mm, 1.0])
    aff[:3, 3] = -c * voxel_mm
    return lab, aff
