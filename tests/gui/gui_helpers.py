"""Helpers shared by the GUI tests (import as ``gui_helpers``)."""

from __future__ import annotations

import numpy as np

from savo_gui.core.params import preset


def quick(steps: int = 2_000_000, n_end: int = 256):
    """The quick-preview preset with another step count."""
    return preset("quick-preview").replace(steps=steps, n_end=n_end)


def hue_mask(img: np.ndarray, rgb, tol_deg: float = 12.0, min_sat: float = 0.35):
    """Pixels of ``img`` (H, W, 3 uint8) whose hue is within ``tol_deg`` of colour ``rgb``
    (shading changes brightness, not hue), ignoring greys."""
    import colorsys

    f = img.astype(float) / 255.0
    mx, mn = f.max(axis=2), f.min(axis=2)
    sat = np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-9), 0)
    r, g, b = f[..., 0], f[..., 1], f[..., 2]
    d = np.maximum(mx - mn, 1e-9)
    h = np.where(mx == r, ((g - b) / d) % 6, np.where(mx == g, (b - r) / d + 2, (r - g) / d + 4))
    h = h * 60.0
    want = colorsys.rgb_to_hsv(*(np.asarray(rgb, float) / 255.0))[0] * 360.0
    dh = np.abs((h - want + 180.0) % 360.0 - 180.0)
    return (dh <= tol_deg) & (sat >= min_sat) & (mx > 0.15)


class BusyHelper:
    """A helper thread inside one unit of ``gate``'s work (``with gate.work()``) from
    :meth:`start` until :meth:`finish`, as the plot thread is while it draws."""

    def __init__(self, gate):
        import threading

        self.gate = gate
        self._inside, self._leave = threading.Event(), threading.Event()
        self._thread = threading.Thread(target=self._run)

    def _run(self) -> None:
        with self.gate.work():
            self._inside.set()
            self._leave.wait(30.0)

    def start(self) -> BusyHelper:
        self._thread.start()
        assert self._inside.wait(5.0), "the helper did not get into its unit of work"
        return self

    def finish(self) -> None:
        self._leave.set()
        self._thread.join(5.0)
