"""Help > Keyboard shortcuts: every shortcut of the window, read from what defines it.

The menus' shortcuts come from the window's QActions themselves (walked menu by menu), the
slice views' keys and mouse from :data:`.slice_view.KEY_BINDINGS` and
:data:`.slice_view.MOUSE_BINDINGS` (the table ``keyPressEvent`` runs on), the 3-D view's from
:class:`.vtk_widget.NativeInteractor`. Nothing is copied by hand, so the page cannot drift
from the application; docs/gui.md carries :func:`markdown` of it (a test checks it is current).
"""

from __future__ import annotations

import html

from PySide6.QtGui import QAction, QKeySequence, QShortcut
from PySide6.QtWidgets import QDialog, QDialogButtonBox, QMenu, QTextBrowser, QVBoxLayout

from .slice_view import KEY_BINDINGS, MOUSE_BINDINGS
from .vtk_widget import NativeInteractor

__all__ = ["shortcut_sections", "markdown", "ShortcutsDialog", "show_shortcuts"]

_NATIVE = QKeySequence.SequenceFormat.NativeText


def _words(text: str) -> str:
    """A menu entry as the user reads it: "&Save session as..." -> "Save session as"."""
    return text.replace("&&", "\0").replace("&", "").replace("\0", "&").rstrip(".").strip()


def _keys(sequences) -> str:
    return ", ".join(s.toString(_NATIVE) for s in sequences if not s.isEmpty())


def _menu_rows(menu: QMenu, path: str, seen: list) -> list[tuple[str, str]]:
    rows = []
    for action in menu.actions():
        if action.isSeparator():
            continue
        where = f"{path} > {_words(action.text())}"
        if action.menu() is not None:
            rows += _menu_rows(action.menu(), where, seen)
        elif action.shortcuts():
            seen.append(action)
            rows.append((_keys(action.shortcuts()), where))
    return rows


def shortcut_sections(window) -> list[tuple[str, str, list[tuple[str, str]]]]:
    """[(section title, what its first column holds, [(keys or mouse, what it does)])] for
    ``window``: the menus' shortcuts (each as its menu path), any other shortcut of the
    window, the slice views' keys and mouse, the 3-D view's."""
    seen: list = []  # the actions themselves (an id could be reused once one is collected)
    menus = []
    for top in window.menuBar().actions():
        if top.menu() is not None:
            menus += _menu_rows(top.menu(), _words(top.text()), seen)
    other = [
        (_keys(a.shortcuts()), _words(a.text()) or a.objectName())
        for a in window.findChildren(QAction)
        if a.shortcuts() and not any(a is b for b in seen) and a.isVisible()
    ]
    other += [
        (s.key().toString(_NATIVE), s.whatsThis() or s.objectName())
        for s in window.findChildren(QShortcut)
        if not s.key().isEmpty()
    ]
    slice_keys = [
        (_keys(QKeySequence(k) for k in keys), does) for keys, does, _method, _arg in KEY_BINDINGS
    ]
    view3d = list(NativeInteractor.MOUSE_BINDINGS) + [
        (key.upper(), does) for key, does in NativeInteractor.VTK_KEYS.items()
    ]
    sections = [("Menus", "keys", menus)]
    if other:
        sections.append(("Elsewhere in the window", "keys", other))
    sections += [
        ("Slice views: keys (click a view first)", "keys", slice_keys),
        ("Slice views: mouse", "mouse", list(MOUSE_BINDINGS)),
        ("3-D view (click it first for the key)", "mouse or key", view3d),
    ]
    return sections


def markdown(window) -> str:
    """The shortcuts as Markdown tables (docs/gui.md holds this text)."""
    out = []
    for title, what, rows in shortcut_sections(window):
        out += [f"**{title}**", "", f"| {what} | action |", "|---|---|"]
        out += [f"| {keys} | {does} |" for keys, does in rows]
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def _html(window) -> str:
    parts = []
    for title, _what, rows in shortcut_sections(window):
        parts.append(f"<h3>{html.escape(title)}</h3><table cellspacing=0 cellpadding=3>")
        parts += [
            f"<tr><td><b>{html.escape(keys)}</b></td><td>{html.escape(does)}</td></tr>"
            for keys, does in rows
        ]
        parts.append("</table>")
    return "".join(parts)


class ShortcutsDialog(QDialog):
    """A non-modal page listing :func:`shortcut_sections`, made when it is opened (so a
    shortcut added since is on it)."""

    def __init__(self, window):
        super().__init__(window)
        self.setObjectName("shortcuts_dialog")
        self.setWindowTitle("Keyboard shortcuts")
        self.browser = QTextBrowser()
        lay = QVBoxLayout(self)
        lay.addWidget(self.browser)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Close)
        buttons.rejected.connect(self.close)
        lay.addWidget(buttons)
        self.resize(560, 640)
        self.refresh()

    def refresh(self) -> None:
        self.browser.setHtml(_html(self.parent()))


def show_shortcuts(window, *_checked) -> ShortcutsDialog:
    """Help > Keyboard shortcuts: one dialog, brought to the front if open already."""
    dialog = getattr(window, "shortcuts_dialog", None)
    if dialog is None:
        dialog = window.shortcuts_dialog = ShortcutsDialog(window)
    dialog.refresh()
    dialog.show()
    dialog.raise_()
    dialog.activateWindow()
    return dialog
