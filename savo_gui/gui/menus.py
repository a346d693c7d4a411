"""The window's menus: File, Edit, View, Run, Export, Help.

Every action calls a method of the window's helpers; ``window.menu_actions`` maps a short
name to each QAction so tests and the toolbar can find them, and ``window.menu_words`` to
the words a user sees ("File > Open angiogram"), with which messages name what they did.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import QMenu

from savo_gui import __version__
from savo_gui.io.rundir import read_status

from .exports import EXPORTS
from .inputs import TISSUE_KINDS
from .runs_panel import STATE_WORDS
from .shortcuts import show_shortcuts

__all__ = ["build_menus"]


def _act(window, menu: QMenu, key: str, text: str, slot, shortcut=None, tip: str = ""):
    a = QAction(text, window)
    if shortcut is not None:
        a.setShortcut(QKeySequence(shortcut))
    if tip:
        a.setStatusTip(tip)
        a.setToolTip(tip)
    a.triggered.connect(slot)
    menu.addAction(a)
    window.menu_actions[key] = a
    window.menu_words[key] = f"{_plain(menu.title())} > {_plain(text)}"
    return a


def _plain(text: str) -> str:
    """A menu's or an action's words as shown: no '&' mnemonic, no trailing '...'."""
    return text.replace("&&", "\0").replace("&", "").replace("\0", "&").removesuffix("...")


def build_menus(w) -> None:
    w.menu_actions, w.menu_words = {}, {}
    mb = w.menuBar()
    inputs, exports = w.inputs, w.exports

    f = mb.addMenu("&File")
    _act(
        w,
        f,
        "demo",
        "Open demo: &left hemisphere",
        partial(inputs.open_demo, "left-hemisphere"),
        "Ctrl+D",
        "The embedded MNI left hemisphere with its vessel map and root",
    )
    _act(
        w,
        f,
        "demo_whole_brain",
        "Open demo: &whole brain",
        partial(inputs.open_demo, "whole-brain"),
        None,
        "The embedded MNI whole brain (both hemispheres, cerebellum, brain stem) with its "
        "vessel map; the tree starts at the left ICA terminus",
    )
    for kind, (text, _files) in TISSUE_KINDS.items():
        _act(
            w,
            f,
            f"open_{kind}",
            text + "...",
            partial(inputs.open_tissue_dialog, kind),
            "Ctrl+O" if kind == "labels" else None,
        )
    _act(
        w,
        f,
        "open_angiogram",
        "Open &angiogram...",
        inputs.open_angiogram_dialog,
        None,
        "A TOF MRA (any grid); resampled onto the tissue for display",
    )
    _act(
        w,
        f,
        "open_run",
        "Open &run directory...",
        inputs.open_run_dialog,
        None,
        "Reopen a run; Start resumes it where it stopped",
    )
    f.addSeparator()
    _act(w, f, "open_session", "Open &session...", inputs.open_session_dialog)
    _act(w, f, "save_session", "Save session &as...", inputs.save_session_dialog, "Ctrl+S")
    _act(
        w,
        f,
        "save_run_as",
        "Save run as...",
        exports.save_run_as_dialog,
        None,
        "Write an anneal whose checkpoint could not be saved to another folder",
    )
    f.addSeparator()
    w.recent_menu = f.addMenu("Recent")
    w.recent_menu.aboutToShow.connect(partial(_fill_recent, w))
    f.addSeparator()
    _act(w, f, "quit", "&Quit", w.close, "Ctrl+Q")

    e = mb.addMenu("&Edit")
    undo = w.doc.undo_stack.createUndoAction(w, "&Undo")
    undo.setShortcut(QKeySequence.StandardKey.Undo)
    redo = w.doc.undo_stack.createRedoAction(w, "&Redo")
    redo.setShortcut(QKeySequence.StandardKey.Redo)
    e.addAction(undo)
    e.addAction(redo)
    w.menu_actions["undo"], w.menu_actions["redo"] = undo, redo
    # say what was undone or redone (the step just undone is the one Redo would do again)
    stack = w.doc.undo_stack
    undo.triggered.connect(lambda: w.notifier.status(f"Undone: {stack.redoText()}"))
    redo.triggered.connect(lambda: w.notifier.status(f"Redone: {stack.undoText()}"))
    # an edit still in its box (the menu takes no focus from it) is one step before undoing
    e.aboutToShow.connect(w.form.commit)

    v = mb.addMenu("&View")
    for name in ("bottom", "side", "top"):
        _act(w, v, f"view_{name}", f"3-D view from the {name}", getattr(w.view3d, f"view_{name}"))
    mirror = _act(w, v, "mirror", "Mirror to the whole brain", w.view3d.set_mirrored)
    mirror.setCheckable(True)
    w.view3d.mirror_box.toggled.connect(mirror.setChecked)
    w.doc.tissueChanged.connect(partial(_offer_mirror, w))
    slices = _act(w, v, "slice_planes", "Slices in the 3-D view", w.view3d.set_slices_shown)
    slices.setCheckable(True)
    slices.setChecked(w.view3d.slices_shown)
    slices.setStatusTip("Outline the slices the slice views show (their frames' colours)")
    w.view3d.slicesShownChanged.connect(slices.setChecked)
    marker = _act(
        w, v, "orientation_marker", "Orientation cube in the 3-D view", w.view3d.set_marker_shown
    )
    marker.setCheckable(True)
    marker.setChecked(w.view3d.marker_shown)
    w.view3d.markerShownChanged.connect(marker.setChecked)
    _act(
        w,
        v,
        "draw_every_vessel",
        "Draw every vessel",
        w.draw_every_vessel,
        None,
        "Every vessel as a tube, however long it takes to draw (a stopped random tree can "
        "take a second a frame)",
    )
    v.addSeparator()
    v.addAction(w.run_dock.toggleViewAction())
    v.addAction(w.plots_dock.toggleViewAction())
    runs = w.runs_dock.toggleViewAction()
    runs.setStatusTip("Every run in the runs folder: reopen, resume, compare or delete")
    v.addAction(runs)
    w.menu_actions["runs"] = runs

    r = mb.addMenu("&Run")
    _act(w, r, "start", "&Start", w.start_run, "F5")
    _act(w, r, "pause", "&Pause", w.controller.pause, "F6")
    _act(w, r, "resume", "&Resume", w.controller.resume, "F7")
    _act(w, r, "stop", "S&top", w.controller.stop, "F8")
    r.addSeparator()
    _act(
        w,
        r,
        "occlude",
        "What if an inlet is &blocked...",
        w.occlusion.open_dialog,
        None,
        "Block an inlet (or reduce its flow) of the selected or open run and anneal again",
    )
    _act(
        w,
        r,
        "territory_shift",
        "Show the territory shift",
        w.occlusion.show_target_shift,
        None,
        "The territories before and after a what-if occlusion side by side",
    )
    r.aboutToShow.connect(w.occlusion.refresh)
    w.occlusion.refresh()

    x = mb.addMenu("E&xport")
    for kind, (text, _filter, _ending) in EXPORTS.items():
        _act(w, x, f"export_{kind}", text + "...", partial(exports.dialog, kind))
    x.addSeparator()
    _act(
        w,
        x,
        "export_all",
        "Export all...",
        exports.export_all_dialog,
        "Ctrl+E",
        "Every export above, and the tree.csv table, into one folder",
    )
    _act(
        w,
        x,
        "export_render",
        "Render with POV-Ray...",
        exports.render_povray_dialog,
        None,
        "Write the POV-Ray scene, render it and show the picture",
    )

    h = mb.addMenu("&Help")
    _act(
        w,
        h,
        "shortcuts",
        "&Keyboard shortcuts",
        partial(show_shortcuts, w),
        "Ctrl+/",
        "Every shortcut of the menus, the slice views and the 3-D view",
    )
    _act(w, h, "notices", "Demo data notices", partial(_show_notices, w))
    _act(w, h, "about", "&About SAVO Studio", partial(_about, w), "F1")


#: why View > Mirror to the whole brain is not offered for a tissue of both hemispheres
NO_MIRROR = "The tissue holds both hemispheres already: there is nothing to mirror"


def both_hemispheres(tissue) -> bool:
    """Whether ``tissue`` reaches well across the midline (world x = 0) on both sides: a
    whole brain, which mirroring a hemisphere would only double."""
    lo, hi = (float(v[0]) for v in tissue.bounds_mm)
    width = hi - lo
    return width > 0 and min(-lo, hi) > 0.2 * width


def _offer_mirror(w) -> None:
    """View > Mirror (and the 3-D view's Mirror box) only for a single hemisphere."""
    t = w.doc.tissue
    whole = t is not None and both_hemispheres(t)
    mirror = w.menu_actions["mirror"]
    if whole and w.view3d.mirrored:
        w.view3d.set_mirrored(False)
    for item in (mirror, w.view3d.mirror_box):
        item.setEnabled(not whole)
    mirror.setToolTip(NO_MIRROR if whole else "Mirror the hemisphere about the mid-sagittal plane")
    mirror.setStatusTip(mirror.toolTip())
    w.view3d.mirror_box.setToolTip(
        NO_MIRROR if whole else "Mirror the hemisphere about the mid-sagittal plane (whole brain)"
    )


def _fill_recent(w) -> None:
    m = w.recent_menu
    m.clear()
    entries = w.settings.recent()
    if not entries:
        a = m.addAction("(none)")
        a.setEnabled(False)
        return
    for entry in entries:
        a = m.addAction(_recent_label(entry))
        a.setToolTip(" + ".join(entry["paths"]))
        a.triggered.connect(partial(w.inputs.open_recent, entry))
    m.addSeparator()
    m.addAction("Clear", w.settings.clear_recent)


#: how each kind of recent entry reads in File > Recent
_RECENT_KINDS = {
    "run": "Run",
    "session": "Session",
    "angiogram": "Angiogram",
    "labels": "Label map",
    "probabilities": "Probability maps",
    "t1": "T1 + mask",
    "auto": "Tissue",
}


def _recent_label(entry: dict) -> str:
    """ "Run 20261217-0912-demo-256 (stopped at step 1,234 of 5,000)", "Label map
    aseg.nii.gz": the kind in words, the file names (the full paths are the tooltip)."""
    kind = _RECENT_KINDS.get(entry["kind"], entry["kind"])
    names = " + ".join(Path(p).name for p in entry["paths"])
    if entry["kind"] == "run" and entry["paths"]:
        st = read_status(entry["paths"][0])
        if st.get("state", "unknown") == "unknown":
            return f"{kind} {names} (not found)"
        state = STATE_WORDS.get(st["state"], st["state"]).lower()
        step, steps = int(st.get("step", 0)), int(st.get("steps", 0))
        return f"{kind} {names} ({state}, step {step:,} of {steps:,})"
    return f"{kind} {names}"


def _show_notices(w) -> None:
    notices = getattr(w, "demo_notices", None)
    if not notices:
        w.notifier.info(
            "Demo data notices",
            "Open a demo first (File > Open demo: left hemisphere, or whole brain).",
        )
        return
    text = "\n\n".join(f"== {k} ==\n{v[:3000]}" for k, v in notices.items())
    w.notifier.info("Demo data notices", text)


def _about(w) -> None:
    """Help > About (F1): the About dialog, one window, non-blocking (the version is also
    noted in the status bar, never in a second message box); asked for again while it is
    open, the same dialog comes to the front."""
    from .about import APP_NAME, AboutDialog

    dialog = getattr(w, "about_dialog", None)
    if dialog is None:
        dialog = w.about_dialog = AboutDialog(w)
    if dialog.isVisible():
        dialog.raise_()
        dialog.activateWindow()
    else:
        dialog.open()
    w.notifier.status(f"{APP_NAME} {__version__}")  # the status bar, not a second window
