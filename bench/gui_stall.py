"""How long does the GUI's event loop stall while the anneal runs? (target: under 50 ms)

Opens the main window on the demo, starts an anneal of ``--n-end`` terminals (4096, the
paper's) and measures, for ``--seconds`` of running, the gaps between ticks of a 5 ms QTimer:
a gap longer than the interval is time the event loop could not answer the user. The 3-D
view, the live plots and the progress bar update as they do for a user. Prints the longest
stall, percentiles, how many stalls exceeded 50 ms and what the anneal did meanwhile.

Run under a display (Xvfb is fine)::

    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1600x1000x24" \\
        .venv/bin/python bench/gui_stall.py --seconds 30
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n-end", type=int, default=4096)
    ap.add_argument("--seconds", type=float, default=30.0, help="time to measure while running")
    ap.add_argument("--interval-ms", type=float, default=5.0)
    ap.add_argument("--profile", action="store_true", help="also time the GUI-thread slots")
    ap.add_argument("--no-3d", action="store_true", help="diagnosis: no live 3-D meshes")
    ap.add_argument(
        "--preset", default="paper", help="parameter preset (paper: a random tree, the worst case)"
    )
    ap.add_argument("--no-plots", action="store_true", help="diagnosis: live plots hidden")
    ap.add_argument("--worker-nice", type=int, help="diagnosis: the anneal thread's niceness")
    ap.add_argument("--plot-nice", type=int, help="diagnosis: the plot thread's niceness")
    args = ap.parse_args(argv)
    os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
    from PySide6.QtCore import QElapsedTimer, QSettings, Qt, QTimer
    from PySide6.QtWidgets import QApplication

    QApplication.instance() or QApplication(sys.argv[:1])
    tmp = tempfile.mkdtemp(prefix="savo-gui-stall-")
    settings = QSettings(os.path.join(tmp, "settings.ini"), QSettings.Format.IniFormat)
    from savo_gui.core.params import preset
    from savo_gui.gui.main_window import MainWindow

    slot_times = _instrument() if args.profile else {}
    from savo_gui.gui import anneal_worker, plots

    if args.worker_nice is not None:
        anneal_worker.WORKER_NICE = args.worker_nice
    if args.plot_nice is not None:
        plots.PLOT_NICE = args.plot_nice

    win = MainWindow(settings=settings, interactive=False)
    win.resize(1500, 950)
    win.show()
    if not win.inputs.open_demo():
        print(win.notifier.texts())
        return 1
    win.form.set_params(preset(args.preset).replace(n_end=args.n_end, steps=10**10))
    if args.no_3d:
        win.recipe = None
    if args.no_plots:
        win.tabs.setCurrentWidget(win.inspect)
    win.run_panel.folder_edit.setText(os.path.join(tmp, "runs"))

    clock = QElapsedTimer()
    clock.start()
    ticks: list[float] = []
    timer = QTimer()
    timer.setTimerType(Qt.TimerType.PreciseTimer)
    timer.setInterval(int(args.interval_ms))
    timer.timeout.connect(lambda: ticks.append(clock.nsecsElapsed() * 1e-9))
    timer.start()

    from PySide6.QtCore import QEventLoop

    def spin(cond, limit):
        """Run the real event loop (not processEvents) until cond() or limit seconds."""
        loop = QEventLoop()
        t0 = time.perf_counter()
        poll = QTimer()
        poll.setInterval(20)
        poll.timeout.connect(
            lambda: loop.quit() if cond() or time.perf_counter() - t0 >= limit else None
        )
        poll.start()
        loop.exec()
        poll.stop()

    spin(lambda: False, 1.0)  # settle
    t_start = clock.nsecsElapsed() * 1e-9
    win.start_run()
    spin(lambda: win.controller.state == "running", 600)
    t_run = clock.nsecsElapsed() * 1e-9
    t_run_perf = time.perf_counter()
    cpu0, proc0 = time.thread_time(), os.times()
    threads0 = _thread_cpu()
    r0 = win.controller.last_report
    u0 = win.view3d.n_updates
    spin(lambda: False, args.seconds)
    t_end = clock.nsecsElapsed() * 1e-9
    cpu1, proc1 = time.thread_time(), os.times()
    threads1 = _thread_cpu()
    r1 = win.controller.last_report
    u1 = win.view3d.n_updates
    win.controller.stop()
    spin(lambda: win.controller.worker is None, 600)
    timer.stop()

    t = np.asarray(ticks)

    def stalls(a, b):
        sel = t[(t >= a) & (t <= b)]
        gaps = np.diff(sel) * 1e3 - args.interval_ms
        return np.maximum(gaps, 0.0)

    run = stalls(t_run, t_end)
    start = stalls(t_start, t_run)
    steps = r1.step - r0.step
    secs = t_end - t_run
    print(f"SAVO GUI event-loop stall benchmark: demo hemisphere, N_end = {args.n_end}")
    print(
        f"  building the initial tree (worker): {t_run - t_start:.1f} s, longest stall "
        f"{start.max() if start.size else 0:.1f} ms"
    )
    print(
        f"  running {secs:.1f} s: {steps:,} steps ({steps / secs:,.0f} steps/s with the GUI "
        f"live), {u1 - u0} 3-D updates ({(u1 - u0) / secs:.1f}/s), "
        f"{len(win.plots.steps)} plot points"
    )
    print(
        f"  stall (timer gap beyond {args.interval_ms:g} ms): longest {run.max():.1f} ms, "
        f"p99 {np.percentile(run, 99):.1f} ms, p90 {np.percentile(run, 90):.1f} ms, "
        f"median {np.median(run):.1f} ms"
    )
    print(
        f"  stalls over 50 ms: {int((run > 50).sum())} of {run.size} ticks; target: longest "
        f"under 50 ms -> {'met' if run.max() < 50 else 'NOT met'}"
    )
    proc_cpu = (proc1.user + proc1.system) - (proc0.user + proc0.system)
    print(
        f"  CPU time while running: GUI thread {cpu1 - cpu0:.1f} s, whole process "
        f"{proc_cpu:.1f} s, of {secs:.1f} s wall"
    )
    print(f"  machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    busy = {}
    for tid, (name, nice, t1) in threads1.items():
        key = f"{name} (nice {nice})"
        busy[key] = busy.get(key, 0.0) + t1 - threads0.get(tid, (name, nice, 0.0))[2]
    top = sorted(busy.items(), key=lambda kv: -kv[1])[:6]
    print("  CPU by thread: " + ", ".join(f"{k} {v:.1f} s" for k, v in top))
    calls = slot_times.pop("_calls", [])
    for name, v in sorted(slot_times.items(), key=lambda kv: -max(kv[1], default=0)):
        v = np.asarray(v) * 1e3
        print(f"  slot {name}: n={v.size} median {np.median(v):.1f} ms, max {v.max():.1f} ms")
    t_run_pc = t_run_perf
    sel = t[(t >= t_run) & (t <= t_end)]
    if args.profile and sel.size > 1:
        gaps = np.diff(sel) * 1e3 - args.interval_ms
        for k in np.argsort(gaps)[::-1][:5]:
            print(f"  stall: {gaps[k]:.1f} ms ending at {sel[k + 1] - t_run:+.2f} s from running")
    for dt, t0, key in sorted(calls, reverse=True)[:8]:
        print(f"  longest: {key} {dt * 1e3:.1f} ms at {t0 - t_run_pc:+.2f} s from running")
    win.close()
    return 0


def _thread_cpu() -> dict:
    """{tid: (name, nice, CPU seconds)} of this process's threads (Linux /proc)."""
    out = {}
    tick = os.sysconf("SC_CLK_TCK")
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/stat") as fh:
                stat = fh.read()
        except OSError:
            continue
        name = stat[stat.index("(") + 1 : stat.rindex(")")]
        f = stat[stat.rindex(")") + 2 :].split()
        out[tid] = (name, int(f[16]), (int(f[11]) + int(f[12])) / tick)
    return out


def _instrument() -> dict:
    """Wrap the GUI-thread slots that do work with timers (diagnostics only)."""
    import functools

    from pyvistaqt import rwi

    from savo_gui.gui import main_window, plots, run_panel, view3d

    times: dict[str, list[float]] = {}
    targets = [
        (main_window.MainWindow, "_on_update"),
        (view3d.TreeView3D, "_render_now"),
        (view3d.TreeView3D, "set_tree_mesh"),
        (plots.LivePlots, "_tick"),
        (plots.LivePlots, "append"),
        (run_panel.RunPanel, "show_report"),
        (rwi.QVTKRenderWindowInteractor, "paintGL"),
    ]
    for cls, name in targets:
        fn = getattr(cls, name)

        def timed(*a, _fn=fn, _key=f"{cls.__name__}.{name}", **k):
            t0 = time.perf_counter()
            try:
                return _fn(*a, **k)
            finally:
                t1 = time.perf_counter()
                times.setdefault(_key, []).append(t1 - t0)
                times.setdefault("_calls", []).append((t1 - t0, t0, _key))

        setattr(cls, name, functools.wraps(fn)(timed))
    return times


if __name__ == "__main__":
    sys.exit(main())
