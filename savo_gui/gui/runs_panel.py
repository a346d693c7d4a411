"""The Runs panel: every run directory in the runs folder and the recently opened ones, with
their state, size, progress and best cost terms; reopen, resume, compare or delete them.

The list is read by :func:`savo_gui.io.runlist.list_runs` (a few small file reads per run) in
a worker thread, never in the GUI thread, and read again when a run starts or stops, when
the runs folder changes and every few seconds while the panel shows. The panel only shows
and asks; the window opens and resumes runs (``openRequested``, ``resumeRequested``).
Deleting moves a run's folder to the desktop's trash (``QFile.moveToTrash``); only where
there is no trash is it deleted, after a second question.
"""

from __future__ import annotations

import contextlib
import shutil
from collections.abc import Callable
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter
from PySide6.QtCore import QFile, QStandardPaths, Qt, QTimer, Signal
from PySide6.QtGui import QImage, QPixmap, QStandardItem, QStandardItemModel
from PySide6.QtWidgets import (
    QAbstractItemView,
    QDialog,
    QFrame,
    QGridLayout,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QPushButton,
    QTableView,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)
from superqt.utils import create_worker

from savo_gui.io.rundir import RunDirError, read_progress, read_run_params
from savo_gui.io.runlist import RunSummary, list_runs, summarise_run

__all__ = [
    "RunsPanel",
    "CompareDialog",
    "ResumeOffer",
    "COLUMNS",
    "STATE_WORDS",
    "run_cells",
    "history_image",
    "delete_folder",
]

#: how each state reads in the panel
STATE_WORDS = {
    "created": "Not started",
    "running": "Running",
    "stopped": "Stopped",
    "finished": "Finished",
    "failed": "Failed",
    "interrupted": "Interrupted",
    "unknown": "Unreadable",
}
#: the panel's columns: header and what it means
COLUMNS = (
    ("Run", "The run's folder"),
    ("State", "Stopped and interrupted runs can be resumed from their last checkpoint"),
    ("Steps done", "Annealing steps done of the steps planned"),
    ("Unsupplied tissue", "Tissue voxels no terminal supplies, in the best tree (known once "
     "the run has stopped or finished)"),
    ("Terminals", "Number of terminal vessels (N_end)"),
    ("Supply score", "C_s: 10 for every unsupplied voxel plus the overlap of the terminals' "
     "supply spheres; lower is better"),
    ("Pumping power", "C_w: the power that pumps the blood through the best tree"),
    ("Blood volume", "The best tree's blood volume"),
    ("Started", "When the run was made (local time)"),
)  # fmt: skip
#: rows of the comparison besides the panel's columns
_MORE = (
    ("Tissue", "The tissue the run was made from"),
    ("Volume cost", "C_v: the metabolic cost of the tree's blood volume (m_b x volume)"),
    ("Exclusion penalty", "C_o: vessels wider than the exclusion radius inside tissue"),
    ("Total cost", "A_wv (C_w + C_v) + A_o C_o + A_s C_s"),
)
SORT_ROLE = Qt.ItemDataRole.UserRole + 1
PATH_ROLE = Qt.ItemDataRole.UserRole + 2
#: while the panel shows, the list is read again this often (runs of other programs move on)
REFRESH_MS = 10_000


def _power(watts: float) -> str:
    if watts < 1e-3:
        return f"{watts * 1e6:.3g} µW"
    if watts < 1.0:
        return f"{watts * 1e3:.3g} mW"
    return f"{watts:.3g} W"


def run_cells(run: RunSummary) -> dict[str, tuple[str, object]]:
    """Every quantity of a run as (text, sort value), keyed by the column or row name."""
    t = run.terms
    out: dict[str, tuple[str, object]] = {
        "Run": (run.name, run.name.lower()),
        "Tissue": (run.tissue_name or "-", run.tissue_name),
        "State": (STATE_WORDS.get(run.state, run.state), run.state),
        "Terminals": (f"{run.n_end:,}" if run.n_end else "-", run.n_end or 0),
        "Steps done": (
            f"{run.step:,} / {run.steps:,}" if run.steps else "-",
            run.step / run.steps if run.steps else 0.0,
        ),
        "Started": (
            run.when.astimezone().strftime("%Y-%m-%d %H:%M") if run.when else "-",
            run.when.timestamp() if run.when else 0.0,
        ),
    }
    if t is None:
        for key in ("Unsupplied tissue", "Supply score", "Pumping power", "Blood volume"):
            out[key] = ("-", float("inf"))
        for key in ("Volume cost", "Exclusion penalty", "Total cost"):
            out[key] = ("-", float("inf"))
        return out
    n, frac = t.uncovered_voxels, t.uncovered_fraction
    if n is None:
        out["Unsupplied tissue"] = ("-", float("inf"))
    else:
        share = "" if frac is None else f" ({100 * frac:.1f} %)"
        out["Unsupplied tissue"] = (f"{n:,} voxels{share}", n)
    out["Supply score"] = (f"{t.supply:,}", t.supply)
    out["Pumping power"] = (_power(t.pumping_w), t.pumping_w)
    out["Blood volume"] = (f"{t.volume_ml:.3g} ml", t.volume_ml)
    out["Volume cost"] = (_power(t.volume_cost_w), t.volume_cost_w)
    out["Exclusion penalty"] = (f"{t.exclusion:.3g} m⁶", t.exclusion)
    out["Total cost"] = (f"{t.total:.4g}", t.total)
    return out


def _tooltip(run: RunSummary) -> str:
    lines = [str(run.path)]
    if run.tissue_name:
        lines.append(f"tissue: {run.tissue_name}")
    if run.message:
        lines.append(run.message)
    if run.problem:
        lines.append(run.problem)
    if run.terms is not None and run.terms.source == "progress.csv":
        lines.append("best terms so far (from progress.csv)")
    return "\n".join(lines)


def delete_folder(path) -> str:
    """Move ``path`` to the trash: "" if done, else why not (the folder is then left)."""
    # Qt's freedesktop trash is made inside the user's data folder (~/.local/share), and
    # fails where that does not exist yet (a fresh home folder)
    data = QStandardPaths.writableLocation(QStandardPaths.StandardLocation.GenericDataLocation)
    if data:
        with contextlib.suppress(OSError):
            Path(data).mkdir(parents=True, exist_ok=True)
    got = QFile.moveToTrash(str(path))  # a bool, or (bool, where) in some PySide6 versions
    ok = got[0] if isinstance(got, tuple) else bool(got)
    return "" if ok else "the desktop's trash cannot take it here"


# --------------------------------------------------------------------------- the panel
class RunsPanel(QWidget):
    """The list of runs.

    Parameters
    ----------
    notifier : Notifier
        Asks before deleting and reports problems.
    sources : callable
        ``() -> (runs folder, [recent run directories])``: what to list.
    in_use : callable, optional
        ``(path) -> bool``: whether this window is running that run (refused for deletion
        even before its lock file exists).
    """

    openRequested = Signal(object)  # Path
    resumeRequested = Signal(object)  # Path
    deleted = Signal(list)  # [Path]
    scanned = Signal(list)  # [RunSummary] after every reading of the list

    def __init__(self, notifier, sources: Callable, in_use: Callable | None = None, parent=None):
        super().__init__(parent)
        self.notifier = notifier
        self._sources = sources
        self._in_use = in_use or (lambda path: False)
        self.runs: list[RunSummary] = []
        self.n_scans = 0
        self._worker = None
        self._again = False
        self._closing = False
        self.compare_dialog: CompareDialog | None = None

        lay = QVBoxLayout(self)
        lay.setContentsMargins(2, 2, 2, 2)
        top = QHBoxLayout()
        self.where_label = QLabel("")
        self.where_label.setWordWrap(True)
        top.addWidget(self.where_label, 1)
        self.refresh_button = QPushButton("Refresh")
        self.refresh_button.setToolTip("Read the runs folder again")
        self.refresh_button.clicked.connect(self.refresh)
        top.addWidget(self.refresh_button)
        lay.addLayout(top)

        self.model = QStandardItemModel(0, len(COLUMNS), self)
        self.model.setSortRole(SORT_ROLE)
        for i, (name, tip) in enumerate(COLUMNS):
            head = QStandardItem(name)
            head.setToolTip(tip)
            self.model.setHorizontalHeaderItem(i, head)
        self.table = QTableView()
        self.table.setModel(self.model)
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QAbstractItemView.SelectionMode.ExtendedSelection)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.setSortingEnabled(True)
        self.table.sortByColumn(len(COLUMNS) - 1, Qt.SortOrder.DescendingOrder)
        self.table.verticalHeader().hide()
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        self.table.doubleClicked.connect(self._on_double_click)
        self.table.selectionModel().selectionChanged.connect(self._update_buttons)
        lay.addWidget(self.table, 1)

        buttons = QGridLayout()  # two by two: all four fit a narrow dock
        self.open_button = QPushButton("Open")
        self.open_button.setToolTip("Reopen the run: tissue, root, parameters, angiogram, plots")
        self.resume_button = QPushButton("Resume")
        self.resume_button.setToolTip("Reopen the run and continue it from its last checkpoint")
        self.compare_button = QPushButton("Compare")
        self.compare_button.setToolTip("The selected runs' best terms side by side")
        self.delete_button = QPushButton("Delete...")
        self.delete_button.setToolTip("Move the selected run folders to the trash")
        for i, (b, slot) in enumerate(
            (
                (self.open_button, self.open_selected),
                (self.resume_button, self.resume_selected),
                (self.compare_button, self.compare_selected),
                (self.delete_button, self.delete_selected),
            )
        ):
            b.clicked.connect(slot)
            buttons.addWidget(b, i // 2, i % 2)
        lay.addLayout(buttons)
        self.note_label = QLabel("")
        self.note_label.setWordWrap(True)
        lay.addWidget(self.note_label)
        self._update_buttons()

        self._soon = QTimer(self)  # many changes at once: one reading
        self._soon.setSingleShot(True)
        self._soon.setInterval(300)
        self._soon.timeout.connect(self.refresh)
        self._timer = QTimer(self)
        self._timer.setInterval(REFRESH_MS)
        self._timer.timeout.connect(self._on_timer)
        self._timer.start()

    # --- reading the list (in a worker thread) ---
    def refresh(self) -> None:
        """Read the list again, off the GUI thread; the table follows when it is read."""
        if self._closing:
            return
        if self._worker is not None:
            self._again = True
            return
        folder, extra = self._sources()
        self.where_label.setText(f"Runs in {folder} and recently opened ones")
        w = create_worker(list_runs, folder, list(extra), _start_thread=False, _ignore_errors=True)
        w.returned.connect(self._on_scanned)
        w.finished.connect(self._on_scan_done)
        self._worker = w
        w.start()

    def refresh_soon(self) -> None:
        self._soon.start()

    def _on_timer(self) -> None:
        if self.isVisible():
            self.refresh()

    def _on_scan_done(self) -> None:
        self._worker = None
        if self._again:
            self._again = False
            self.refresh()

    def _on_scanned(self, runs: list) -> None:
        keep = set(self.selected_paths())
        self.runs = list(runs)
        self.n_scans += 1
        self.table.setSortingEnabled(False)
        self.model.removeRows(0, self.model.rowCount())
        for run in self.runs:
            cells = run_cells(run)
            tip = _tooltip(run)
            items = []
            for name, _ in COLUMNS:
                text, key = cells[name]
                it = QStandardItem(text)
                it.setData(key, SORT_ROLE)
                it.setData(str(run.path), PATH_ROLE)
                it.setToolTip(tip)
                if name not in ("Run", "State", "Started"):
                    it.setTextAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
                items.append(it)
            self.model.appendRow(items)
        self.table.setSortingEnabled(True)
        sel = self.table.selectionModel()
        for r in range(self.model.rowCount()):
            if Path(self.model.item(r, 0).data(PATH_ROLE)) in keep:
                sel.select(
                    self.model.index(r, 0),
                    sel.SelectionFlag.Select | sel.SelectionFlag.Rows,
                )
        bad = sum(1 for r in self.runs if r.problem)
        resumable = sum(1 for r in self.runs if r.resumable)
        note = f"{len(self.runs)} run{'s' * (len(self.runs) != 1)}"
        if resumable:
            note += f", {resumable} can be resumed"
        if bad:
            note += f"; {bad} could not be read (hover for why)"
        self.note_label.setText(note)
        self._update_buttons()
        self.scanned.emit(self.runs)

    # --- selection ---
    def selected_paths(self) -> list[Path]:
        rows = sorted({i.row() for i in self.table.selectionModel().selectedRows()})
        return [Path(self.model.item(r, 0).data(PATH_ROLE)) for r in rows]

    def select(self, paths) -> None:
        """Select the rows of ``paths`` (tests and the window)."""
        want = {Path(p).resolve() for p in paths}
        sel = self.table.selectionModel()
        sel.clearSelection()
        for r in range(self.model.rowCount()):
            if Path(self.model.item(r, 0).data(PATH_ROLE)).resolve() in want:
                sel.select(
                    self.model.index(r, 0), sel.SelectionFlag.Select | sel.SelectionFlag.Rows
                )

    def _summary(self, path: Path) -> RunSummary | None:
        for r in self.runs:
            if r.path == path:
                return r
        return None

    def _update_buttons(self, *_args) -> None:
        paths = self.selected_paths()
        one = self._summary(paths[0]) if len(paths) == 1 else None
        self.open_button.setEnabled(one is not None and not one.problem)
        self.resume_button.setEnabled(one is not None and one.resumable)
        self.compare_button.setEnabled(len(paths) >= 2)
        self.delete_button.setEnabled(bool(paths))

    # --- actions ---
    def _on_double_click(self, index) -> None:
        self.openRequested.emit(Path(self.model.item(index.row(), 0).data(PATH_ROLE)))

    def open_selected(self) -> None:
        paths = self.selected_paths()
        if len(paths) == 1:
            self.openRequested.emit(paths[0])

    def resume_selected(self) -> None:
        paths = self.selected_paths()
        if len(paths) == 1:
            self.resumeRequested.emit(paths[0])

    def compare_selected(self) -> CompareDialog | None:
        paths = self.selected_paths()
        if len(paths) < 2:
            self.notifier.status("Select two or more runs to compare")
            return None
        runs = [summarise_run(p) for p in paths]  # as they are now
        if self.compare_dialog is not None:
            self.compare_dialog.close()
        self.compare_dialog = CompareDialog(runs, self)
        self.compare_dialog.show()
        return self.compare_dialog

    def delete_selected(self) -> list[Path]:
        """Move the selected run folders to the trash, after asking; refuses running runs.
        Returns the folders removed."""
        runs = [summarise_run(p) for p in self.selected_paths()]  # the state now, not listed
        if not runs:
            return []
        busy = [r for r in runs if r.state == "running" or self._in_use(r.path)]
        if busy:
            self.notifier.error(
                "Deleting runs",
                "\n".join(f"{r.path} is running: stop it before deleting it" for r in busy),
            )
            return []
        folders = "\n".join(str(r.path) for r in runs)
        what = "this run folder" if len(runs) == 1 else f"these {len(runs)} run folders"
        if not self.notifier.ask(
            "Delete runs?", f"Move {what} and everything in it to the trash?\n\n{folders}"
        ):
            return []
        gone, done = [], []
        for r in runs:
            why = delete_folder(r.path)
            how = "moved to the trash"
            if why and self.notifier.ask(
                "Delete for good?",
                f"{r.path} cannot be moved to the trash ({why}). Delete it permanently? "
                "This cannot be undone.",
            ):
                try:
                    shutil.rmtree(r.path)
                    why, how = "", "deleted"
                except OSError as e:
                    why = str(e)
            if why:
                self.notifier.error("Deleting runs", f"{r.path} was not deleted: {why}")
            else:
                gone.append(r.path)
                done.append(f"{r.name} {how}")
        if gone:
            self.notifier.status("; ".join(done))
            self.deleted.emit(gone)
            self.refresh()
        return gone

    def shutdown(self) -> None:
        """No more readings (the window is closing)."""
        self._closing = True
        self._timer.stop()
        self._soon.stop()
        if self.compare_dialog is not None:
            self.compare_dialog.close()


# --------------------------------------------------------------------------- comparing
def history_image(runs: list[RunSummary], width: int, height: int) -> QImage:
    """The runs' best supply score and best pumping + volume cost against step, overlaid
    (read from each progress.csv), drawn with matplotlib's Agg renderer: safe in a worker
    thread (no Qt widget is touched; the image is detached)."""
    dpi = 90
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    fig.subplots_adjust(left=0.1, right=0.98, top=0.88, bottom=0.2, wspace=0.3)
    ax_s, ax_w = fig.subplots(1, 2)
    for i, run in enumerate(runs):
        try:
            params = read_run_params(run.path)[0]
        except RunDirError:
            continue
        reps = read_progress(run.path, params)
        x = [r.step for r in reps]
        style = {"color": f"C{i % 10}", "lw": 1.4, "label": run.name}
        ax_s.plot(x, [r.best.c_s for r in reps], **style)
        ax_w.plot(x, [r.best.c_w + r.best.c_v for r in reps], **style)
    ax_s.set_title("Supply score (best tree)", fontsize=9)
    ax_w.set_title("Pumping + volume cost, W (best tree)", fontsize=9)
    for ax in (ax_s, ax_w):
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:,.0f}"))
        ax.set_xlabel("step", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    ax_s.legend(fontsize=7)
    canvas.draw()
    w, h = canvas.get_width_height()
    return QImage(bytes(canvas.buffer_rgba()), w, h, 4 * w, QImage.Format.Format_RGBA8888).copy()


class CompareDialog(QDialog):
    """Two or more runs side by side: a table of their best terms (one column per run) and
    their cost history overlaid (drawn in a worker thread)."""

    ROWS = ("Tissue", *(name for name, _ in COLUMNS if name != "Run"), *(n for n, _ in _MORE[1:]))

    def __init__(self, runs: list[RunSummary], parent=None):
        super().__init__(parent)
        self.setWindowTitle("Compare runs")
        self.runs = runs
        tips = dict(COLUMNS) | dict(_MORE)
        lay = QVBoxLayout(self)
        self.table = QTableWidget(len(self.ROWS), len(runs))
        self.table.setHorizontalHeaderLabels([r.name for r in runs])
        self.table.setVerticalHeaderLabels(list(self.ROWS))
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        for c, run in enumerate(runs):
            cells = run_cells(run)
            for r, name in enumerate(self.ROWS):
                it = QTableWidgetItem(cells[name][0])
                it.setToolTip(tips.get(name, ""))
                self.table.setItem(r, c, it)
        self.table.resizeColumnsToContents()
        self.table.resizeRowsToContents()
        rows = sum(self.table.rowHeight(r) for r in range(len(self.ROWS)))
        self.table.setMinimumHeight(rows + self.table.horizontalHeader().sizeHint().height() + 6)
        lay.addWidget(self.table)
        self.plot_label = QLabel("drawing the cost history...")
        self.plot_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.plot_label.setMinimumSize(640, 260)
        lay.addWidget(self.plot_label, 1)
        self.image: QImage | None = None
        self.resize(780, 760)
        w = create_worker(history_image, runs, 720, 280, _start_thread=False, _ignore_errors=True)
        w.returned.connect(self._on_image)
        w.start()

    def _on_image(self, img: QImage) -> None:
        self.image = img
        self.plot_label.setPixmap(QPixmap.fromImage(img))

    def column(self, name: str) -> dict[str, str]:
        """The texts of run ``name``'s column, by row name (tests)."""
        c = [r.name for r in self.runs].index(name)
        return {row: self.table.item(r, c).text() for r, row in enumerate(self.ROWS)}


# --------------------------------------------------------------------------- the offer
class ResumeOffer(QFrame):
    """A bar over the views offering to resume a stopped or interrupted run (at launch): it
    asks without stopping anything, and stays until answered."""

    resumeRequested = Signal(object)  # Path: reopen the run and continue it
    openRequested = Signal(object)  # Path: reopen it only
    declined = Signal(object)  # RunSummary

    def __init__(self, parent=None):
        super().__init__(parent)
        self.run: RunSummary | None = None
        self.setObjectName("resume_offer")
        self.setFrameShape(QFrame.Shape.StyledPanel)
        self.setStyleSheet("#resume_offer { background: #fff4d6; border: 1px solid #e0b050; }")
        row = QHBoxLayout(self)
        row.setContentsMargins(8, 4, 8, 4)
        self.label = QLabel("")
        self.label.setWordWrap(True)
        row.addWidget(self.label, 1)
        self.resume_button = QPushButton("Resume it")
        self.open_button = QPushButton("Just open it")
        self.dismiss_button = QPushButton("Not now")
        for b, slot in (
            (self.resume_button, self._resume),
            (self.open_button, self._open),
            (self.dismiss_button, self._decline),
        ):
            b.clicked.connect(slot)
            row.addWidget(b)
        self.hide()

    def offer(self, run: RunSummary, last_session: bool) -> str:
        """Show the offer for ``run``; returns its text."""
        self.run = run
        how = "was interrupted" if run.state == "interrupted" else "was stopped"
        whose = "Your last run" if last_session else "The run"
        text = (
            f"{whose} {run.name} {how} at step {run.step:,} of {run.steps:,}. "
            "Resume it where it left off?"
        )
        self.label.setText(text)
        self.label.setToolTip(_tooltip(run))
        self.show()
        return text

    def withdraw(self) -> None:
        self.run = None
        self.hide()

    def _resume(self) -> None:
        if self.run is not None:
            path = self.run.path
            self.withdraw()
            self.resumeRequested.emit(path)

    def _open(self) -> None:
        if self.run is not None:
            path = self.run.path
            self.withdraw()
            self.openRequested.emit(path)

    def _decline(self) -> None:
        if self.run is not None:
            run = self.run
            self.withdraw()
            self.declined.emit(run)
