"""A pyvista plotter in a native child window (VTK's own QWidget-based interactor).

pyvistaqt's ``QtInteractor`` (0.14) is a ``QOpenGLWidget``: VTK draws into a framebuffer
object and Qt composites it with the rest of the window. A window holding one switches every
repaint (a label, the progress bar, a plot) to OpenGL composition of the whole window, which
on Mesa's software rasteriser costs 12-25 ms per repaint; with a 3-D render in the same
event-loop pass that made the window's longest stalls during an anneal (docs/gui.md).

:class:`NativeInteractor` is VTK's ``QVTKRenderWindowInteractor`` with its ``QWidget`` base:
a native child window that VTK renders and swaps into itself, so the rest of the window is
painted by Qt's raster engine and costs ~1 ms a repaint. It is a pyvista ``BasePlotter``
(``add_mesh``, ``screenshot``, ``camera`` ...), as pyvistaqt's interactor is, and offers the
part of its interface the 3-D view uses (``interactor``, ``render``, ``close``).
"""

from __future__ import annotations

import contextlib

import vtkmodules.qt

vtkmodules.qt.QVTKRWIBase = "QWidget"  # before the import below reads it

from PySide6.QtCore import QCoreApplication, Qt  # noqa: E402
from pyvista.plotting import BasePlotter  # noqa: E402
from pyvista.plotting.render_window_interactor import RenderWindowInteractor  # noqa: E402
from vtkmodules.qt.QVTKRenderWindowInteractor import (  # noqa: E402
    QVTKRenderWindowInteractor,
)

__all__ = ["NativeInteractor"]


@contextlib.contextmanager
def _no_base_plotter_init():
    # the Qt bindings continue the cooperative __init__ chain past QWidget into
    # BasePlotter.__init__ with no arguments; it is called explicitly afterwards
    init = BasePlotter.__init__
    BasePlotter.__init__ = lambda *args, **kwargs: None
    try:
        yield
    finally:
        BasePlotter.__init__ = init


class _NoEvents:
    """Stands in for the VTK interactor once closed (Qt may still send leave events)."""

    def __getattr__(self, name):
        return lambda *args, **kwargs: None


class NativeInteractor(QVTKRenderWindowInteractor, BasePlotter):
    """pyvista plotter drawn by VTK into a native child window of ``parent``.

    ``multi_samples``: MSAA samples (0: none); ``lighting``: as ``pyvista.Plotter``.
    Renders only when :meth:`render` is called (and when Qt asks for a repaint).
    """

    def __init__(self, parent=None, multi_samples: int = 0, **kwargs):
        # a native widget makes its ancestors native, and without this its siblings too: every
        # button and dock of the window its own X window, each relayout an expose of this one
        QCoreApplication.setAttribute(Qt.ApplicationAttribute.AA_DontCreateNativeWidgetSiblings)
        with _no_base_plotter_init():
            QVTKRenderWindowInteractor.__init__(self, parent=parent)
        BasePlotter.__init__(self, **kwargs)
        self.interactor = self  # as pyvistaqt's QtInteractor: the widget to lay out
        render_window = self.GetRenderWindow()
        if BasePlotter.render_window.fset is not None:  # pyvista >= 0.50
            self.render_window = render_window
        else:
            self.ren_win = render_window
        render_window.SetMultiSamples(int(multi_samples))
        for renderer in self.renderers:
            renderer.view_isometric()
            render_window.AddRenderer(renderer)
        self._off_screen = False
        self.iren = RenderWindowInteractor(self, interactor=render_window.GetInteractor())
        # every mouse move would otherwise go through pyvista's Python observer
        self.iren.interactor.RemoveObservers("MouseMoveEvent")
        self.iren.initialize()
        self.enable_trackball_style()
        self._first_time = False  # BasePlotter: this window renders when asked

    def render(self) -> None:
        """Render now (the GUI thread only)."""
        if getattr(self, "_closed", False):
            return
        self._rendered = True
        BasePlotter.render(self)

    #: called instead of rendering when Qt asks for a repaint (an expose: the window
    #: uncovered, re-laid out, shown); None renders at once, as VTK's widget does
    on_paint = None

    def paintEvent(self, ev) -> None:
        if getattr(self, "_closed", False):
            return
        if self.on_paint is not None:
            self.on_paint()
        else:
            super().paintEvent(ev)

    #: VTK's one-letter keys act on the scene (w wireframe, s surface, 3 stereo, p pick, f fly
    #: to, j/t joystick/trackball, e/q exit): only these reach VTK (key: what it does, for
    #: Help > Keyboard shortcuts); the others go on to the window's shortcuts
    VTK_KEYS = {"r": "fits the camera to the whole scene"}
    #: what the mouse does in the view (VTK's trackball camera style), for the help page
    MOUSE_BINDINGS = (
        ("Left drag", "turns the scene"),
        ("Shift + left drag, middle drag", "pans"),
        ("Right drag, wheel", "zooms"),
        ("Ctrl + left drag", "spins the scene about the view's axis"),
    )

    def _to_vtk(self, ev) -> bool:
        if ev.text() and ev.text().lower() not in self.VTK_KEYS:
            ev.ignore()
            return False
        return True

    def keyPressEvent(self, ev) -> None:
        if self._to_vtk(ev):
            super().keyPressEvent(ev)

    def keyReleaseEvent(self, ev) -> None:
        if self._to_vtk(ev):
            super().keyReleaseEvent(ev)

    def resizeEvent(self, ev) -> None:
        if not getattr(self, "_closed", False):
            super().resizeEvent(ev)

    def close(self) -> None:
        """Release the render window and its X display connection (VTK opens one of its own
        per window, closed only when the window object is deleted: left open, it would end
        the process when the X server goes away first, as a test run's Xvfb does); the
        widget stays until Qt deletes it."""
        if getattr(self, "_closed", True):
            return
        render_window = self._RenderWindow
        BasePlotter.close(self)
        render_window.Finalize()
        for renderer in list(self.renderers):
            render_window.RemoveRenderer(renderer)
        self._Iren = _NoEvents()
        self._RenderWindow = None
        with contextlib.suppress(AttributeError):
            self.ren_win = None
        self._closed = True
