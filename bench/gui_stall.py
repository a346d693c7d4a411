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
import gc
import os
import sys
import tempfile
import threading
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
    ap.add_argument(
        "--view-backend",
        choices=("native", "qopengl"),
        default="native",
        help="the 3-D view's widget: a native VTK window (default) or pyvistaqt's QOpenGLWidget",
    )
    ap.add_argument(
        "--policy",
        choices=("normal", "batch", "idle"),
        help="diagnosis: the worker's and plot thread's scheduling class (default: as shipped)",
    )
    ap.add_argument("--repeat", type=int, default=3, help="runs in a row in one window")
    ap.add_argument(
        "--no-headless", action="store_true", help="skip the headless baseline (same anneal)"
    )
    ap.add_argument("--headless-only", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument(
        "--no-gate", action="store_true", help="diagnosis: renders do not wait for plot draws"
    )
    ap.add_argument(
        "--render-budget-ms", type=float, help="diagnosis: the live view's render budget"
    )
    args = ap.parse_args(argv)
    if args.headless_only:
        print(f"HEADLESS {_headless_rate(args)!r}")
        return 0
    os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
    from PySide6.QtCore import QElapsedTimer, QSettings, Qt, QTimer
    from PySide6.QtWidgets import QApplication

    QApplication.instance() or QApplication(sys.argv[:1])
    tmp = tempfile.mkdtemp(prefix="savo-gui-stall-")
    settings = QSettings(os.path.join(tmp, "settings.ini"), QSettings.Format.IniFormat)
    from savo_gui.core.params import preset
    from savo_gui.gui.main_window import MainWindow

    slot_times = _instrument() if args.profile else {}
    from savo_gui.gui import anneal_worker, plots, view3d

    view3d.VIEW_BACKEND = args.view_backend

    if args.policy is not None:
        anneal_worker.WORKER_POLICY = plots.PLOT_POLICY = args.policy
    if args.no_gate:
        view3d.GATE_WAIT_MS = 0.0
    if args.render_budget_ms is not None:
        view3d.RENDER_BUDGET_MS = args.render_budget_ms
    if args.worker_nice is not None:
        anneal_worker.WORKER_NICE = args.worker_nice
    if args.plot_nice is not None:
        plots.PLOT_NICE = args.plot_nice

    headless = [] if args.no_headless else [_headless_subprocess(args)]
    win = MainWindow(settings=settings, interactive=False)
    win.resize(1500, 950)
    win.show()
    if not win.inputs.open_demo():
        print(win.notifier.texts())
        return 1
    renders: list[tuple] = []  # (level, render ms, tree cells, GUI CPU ms, llvmpipe run, wait)
    busy_others: list[str] = []  # per render: the threads that ran meanwhile
    gcs: list[tuple] = []  # (perf_counter at the end, generation, ms, thread name)
    live_meshes: list = []  # the last live mesh, drawn again once the anneal has stopped
    _render = win.view3d._render_now
    _set_mesh = win.view3d.set_tree_mesh
    if args.profile:
        gc.callbacks.append(_gc_recorder(gcs))

        def _render_logged():
            c0 = time.thread_time()
            o0, o1 = {}, {}
            s0 = _sched(o0)
            _render()
            s1 = _sched(o1)
            ran = sorted(((o1[k] - o0.get(k, 0)) * 1e-6, k) for k in o1)[::-1]
            busy_others.append(", ".join(f"{_tag(k)} {v:.1f} ms" for v, k in ran[:4] if v > 0.5))
            renders.append(
                (
                    win._shown_level,
                    win.view3d.last_render_ms,
                    win.view3d._tree.n_cells,
                    1e3 * (time.thread_time() - c0),
                    (s1[0] - s0[0]) * 1e-6,
                    (s1[1] - s0[1]) * 1e-6,
                )
            )

        def _set_mesh_kept(mesh, on_drawn=None):
            live_meshes[:] = [mesh.copy()]
            _set_mesh(mesh, on_drawn=on_drawn)

        win.view3d._render_now = _render_logged
        win.view3d.set_tree_mesh = _set_mesh_kept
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

    def run_once(k: int) -> dict:
        timer.start()  # stopped at the end of the last run
        spin(lambda: False, 1.0)  # settle
        sampler = _StackSampler(threading.main_thread().ident) if args.profile else None
        # the tick clock (QElapsedTimer: CLOCK_MONOTONIC) minus time.monotonic()
        clock_offset = clock.nsecsElapsed() * 1e-9 - time.monotonic()
        if sampler is not None:
            sampler.start()
        t_start = clock.nsecsElapsed() * 1e-9
        win.start_run()
        spin(lambda: win.controller.state == "running", 600)
        t_run = clock.nsecsElapsed() * 1e-9
        t_run_perf = time.perf_counter()
        if args.profile:
            pol = {os.SCHED_OTHER: "other", os.SCHED_IDLE: "idle", os.SCHED_BATCH: "batch"}
            desc = []
            for tid in sorted(os.listdir("/proc/self/task"), key=int):
                with open(f"/proc/self/task/{tid}/comm") as fh:
                    name = fh.read().strip()
                p = pol.get(os.sched_getscheduler(int(tid)), "?")
                desc.append(f"{name}/{tid} {p} nice {os.getpriority(os.PRIO_PROCESS, int(tid))}")
            print("  threads:", "; ".join(desc))
        xs0 = _x_server_cpu()
        cpu0, proc0 = time.thread_time(), os.times()
        threads0 = _thread_cpu()
        r0 = win.controller.last_report
        u0 = win.view3d.n_updates
        spin(lambda: False, args.seconds)
        t_end = clock.nsecsElapsed() * 1e-9
        cpu1, proc1 = time.thread_time(), os.times()
        xs1 = _x_server_cpu()
        threads1 = _thread_cpu()
        r1 = win.controller.last_report
        u1 = win.view3d.n_updates
        last_live = live_meshes[0] if live_meshes else None
        win.controller.stop()
        spin(lambda: win.controller.worker is None, 600)
        spin(lambda: win.detail_settled, 120)  # the stopped tree refined, level by level
        spin(lambda: False, 0.5)
        t_stopped = clock.nsecsElapsed() * 1e-9
        idle_renders = []
        if args.profile and last_live is not None:
            # the last live scene again, with no anneal running: what the machine's load adds
            spin(lambda: False, 1.0)
            _set_mesh(last_live)
            for _ in range(10):
                s0, t0 = _sched(), time.perf_counter()
                win.view3d._render_now()
                s1 = _sched()
                idle_renders.append((1e3 * (time.perf_counter() - t0), (s1[0] - s0[0]) * 1e-6))
            win.view3d.screenshot(os.path.join(tmp, "last-live.png"))
            last_live.save(os.path.join(tmp, "last-live.vtp"))
        timer.stop()

        t = np.asarray(ticks)

        def stalls(a, b):
            sel = t[(t >= a) & (t <= b)]
            gaps = np.diff(sel) * 1e3 - args.interval_ms
            return np.maximum(gaps, 0.0)

        run = stalls(t_run, t_end)
        start = stalls(t_start, t_run)
        stopping = stalls(t_end, t_stopped)
        steps = r1.step - r0.step
        secs = t_end - t_run
        print(f"SAVO GUI event-loop stall benchmark: demo hemisphere, N_end = {args.n_end}")
        print(
            f"  building the initial tree (worker): {t_run - t_start:.1f} s, longest stall "
            f"{start.max() if start.size else 0:.1f} ms"
        )
        print(
            f"  stopping (checkpoint, then the tree in more detail): {t_stopped - t_end:.1f} s,"
            f" longest stall {stopping.max() if stopping.size else 0:.1f} ms"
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
        if xs0 is not None and xs1 is not None:
            print(f"  X server (Xvfb/Xorg) CPU time meanwhile: {xs1 - xs0:.1f} s")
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
        if args.profile and renders:
            by_level: dict = {}
            for level, ms, cells, cpu, lrun, lwait in renders:
                by_level.setdefault(level, []).append((ms, cells, cpu, lrun, lwait))
            for level, v in sorted(by_level.items(), key=lambda kv: (kv[0] is None, kv[0] or 0)):
                ms = np.array([a[0] for a in v])
                print(
                    f"  renders at live level {level}: n={ms.size} median {np.median(ms):.1f} ms, "
                    f"max {ms.max():.1f} ms, {int(np.median([a[1] for a in v])):,} cells, "
                    f"GUI-thread CPU median {np.median([a[2] for a in v]):.1f} ms, llvmpipe "
                    f"run {np.median([a[3] for a in v]):.1f} ms "
                    f"wait {np.median([a[4] for a in v]):.1f} ms (median)"
                )
        if args.profile and renders:
            slow = sorted(range(len(renders)), key=lambda i: -renders[i][1])[1:6]
            for i in slow:
                level, ms, cells, cpu, lrun, lwait = renders[i]
                print(
                    f"  slow render: {ms:.1f} ms at level {level} ({cells:,} cells): GUI thread "
                    f"{cpu:.1f} ms CPU, llvmpipe run {lrun:.1f} ms, waiting for a core "
                    f"{lwait:.1f} ms; threads that ran: {busy_others[i]}"
                )
        if idle_renders:
            a = np.array(idle_renders)
            print(
                f"  the last live scene ({last_live.n_cells:,} cells) with no anneal running: "
                f"render median {np.median(a[:, 0]):.1f} ms, max {a[:, 0].max():.1f} ms, llvmpipe "
                f"run {np.median(a[:, 1]):.1f} ms; picture {os.path.join(tmp, 'last-live.png')}"
            )
        t_run_pc = t_run_perf
        sel = t[(t >= t_run) & (t <= t_end)]
        if sampler is not None:
            sampler.halt()
        if args.profile and sel.size > 1:
            whole = t[(t >= t_start) & (t <= t_stopped)]
            gaps = np.diff(whole) * 1e3 - args.interval_ms
            for k in np.argsort(gaps)[::-1][:6]:
                a, b = whole[k] - clock_offset, whole[k + 1] - clock_offset
                print(
                    f"  stall: {gaps[k]:.1f} ms ending at {whole[k + 1] - t_run:+.2f} s from "
                    f"running; the GUI thread was in: {sampler.where(a, b)}"
                )
        for dt, t0, key in sorted(calls, reverse=True)[:8]:
            print(f"  longest: {key} {dt * 1e3:.1f} ms at {t0 - t_run_pc:+.2f} s from running")
        stop_ms = float(stopping.max()) if stopping.size else 0.0
        return {"run_ms": float(run.max()), "stop_ms": stop_ms, "rate": steps / secs}

    results = [run_once(k) for k in range(args.repeat)]
    win.close()
    if not args.no_headless:  # before and after: the machine's drift shows
        headless.append(_headless_subprocess(args))
    _summary(args, results, headless)
    return 0


def _headless_rate(args) -> float:
    """Steps/s of the same anneal (demo, preset, N_end, seed 0) as ``savo run`` runs it: the
    run service with the command line's chunks, no window, over the same ``--seconds`` from
    the first chunk on (the initial tree built)."""
    from savo_gui.core.annealer import Annealer
    from savo_gui.core.params import preset
    from savo_gui.io.demo import load_demo
    from savo_gui.io.rundir import RunService, run_chunks

    demo = load_demo()
    params = preset(args.preset).replace(n_end=args.n_end, steps=10**10)
    ann = Annealer(demo.tissue, demo.root_mm, params, 0)
    service = RunService(run_chunks(ann, None))
    t0 = s0 = None
    for _chunk in service:
        if t0 is None:
            t0, s0 = time.perf_counter(), ann.step
        elif time.perf_counter() - t0 >= args.seconds:
            break
    rate = (ann.step - s0) / (time.perf_counter() - t0)
    print(f"headless (savo run's loop, no window): {rate:,.0f} steps/s over {args.seconds:g} s")
    return rate


def _headless_subprocess(args) -> float:
    """:func:`_headless_rate` in a process of its own, as ``savo run`` would be."""
    import subprocess

    cmd = [sys.executable, __file__, "--headless-only", "--seconds", str(args.seconds)]
    cmd += ["--n-end", str(args.n_end), "--preset", args.preset]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    print(out.split("HEADLESS")[0].strip())
    return float(out.split("HEADLESS")[1])


def _summary(args, results: list[dict], headless: list[float]) -> None:
    print(f"summary of {len(results)} runs in a row (targets: issue 16, point 8):")
    for k, r in enumerate(results, start=1):
        ratio = f", {r['rate'] / np.mean(headless):.0%} of headless" if headless else ""
        print(
            f"  run {k}: {r['rate']:,.0f} steps/s with the window live{ratio}; longest stall "
            f"running {r['run_ms']:.1f} ms, stopping {r['stop_ms']:.1f} ms"
        )
    ok_run = all(r["run_ms"] < 50 for r in results)
    ok_stop = all(r["stop_ms"] < 100 for r in results)
    print(f"  no stall over 50 ms while running: {'met' if ok_run else 'NOT met'}")
    print(f"  no stall over 100 ms when stopping: {'met' if ok_stop else 'NOT met'}")
    if headless:
        ratio = min(r["rate"] for r in results) / np.mean(headless)
        hs = " and ".join(f"{h:,.0f}" for h in headless)
        print(
            f"  at least 80 % of the headless steps/s ({hs} before and after): worst run "
            f"{ratio:.0%} -> {'met' if ratio >= 0.8 else 'NOT met'}"
        )


class _StackSampler(threading.Thread):
    """Samples where a thread is (its innermost Python frames) every few milliseconds, so
    that a stall of the event loop can be put down to the code that held it."""

    def __init__(self, ident: int, period_s: float = 0.004):
        super().__init__(daemon=True)
        self.target, self.period_s = ident, period_s
        self.samples: list[tuple[float, str]] = []
        self.others: list[tuple[float, dict]] = []
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.wait(self.period_s):
            frames = sys._current_frames()
            now = time.monotonic()
            self.samples.append((now, self._describe(frames.get(self.target))))
            if len(self.samples) > 1 and now - self.samples[-2][0] > 5 * self.period_s:
                # a gap in the samples (a thread held the GIL): where every other thread was
                self.others.append(
                    (now, {k: self._describe(f) for k, f in frames.items() if k != self.target})
                )

    @staticmethod
    def _describe(frame) -> str:
        where = []
        while frame is not None and len(where) < 3:
            code = frame.f_code
            where.append(f"{os.path.basename(code.co_filename)}:{frame.f_lineno} {code.co_name}")
            frame = frame.f_back
        return " < ".join(where)

    def holder(self, a: float, b: float) -> str:
        """For a stall with no sample of the GUI thread: where the other threads were at the
        first sample after it (the one that held the GIL released it there)."""
        after = [o for t, o in self.others if t >= b - 1e-3]
        if not after:
            return "?"
        names = {t.ident: t.name for t in threading.enumerate()}
        return "; ".join(
            f"{names.get(k, k)}: {w}" for k, w in after[0].items() if w and "_StackSampler" not in w
        )

    def halt(self) -> None:
        self._halt.set()
        self.join(1.0)

    def where(self, a: float, b: float) -> str:
        """The most frequent place in (a, b) (time.monotonic() seconds), with its share."""
        got = [w for t, w in self.samples if a < t < b]
        if len(got) * self.period_s * 1e3 < 0.2 * (b - a) * 1e3:
            return f"(no samples: the GIL was held; then: {self.holder(a, b)})"
        best = max(set(got), key=got.count)
        return f"{best} ({got.count(best)}/{len(got)} samples)"


def _gc_recorder(out: list):
    """A ``gc.callbacks`` entry appending (end, generation, ms, thread name) to ``out``."""
    t0 = {}

    def record(phase, info):
        if phase == "start":
            t0["t"] = time.perf_counter()
        elif "t" in t0:
            t1 = time.perf_counter()
            ms = 1e3 * (t1 - t0["t"])
            out.append((t1, info["generation"], ms, threading.current_thread().name))

    return record


def _sched(others: dict | None = None) -> tuple[int, int]:
    """(run, wait) ns of the OpenGL rasteriser's threads (Linux schedstat: time on a core and
    time runnable but waiting for one); ``others`` gets every thread's run ns."""
    run = wait = 0
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/comm") as fh:
                name = fh.read().strip()
            with open(f"/proc/self/task/{tid}/schedstat") as fh:
                a, b, _ = fh.read().split()
        except OSError:
            continue
        if others is not None:
            others[f"{name}/{tid}"] = int(a)
        if name.startswith("llvmpipe"):
            run, wait = run + int(a), wait + int(b)
    return run, wait


def _tag(key: str) -> str:
    """``name/tid`` with the thread's scheduling class when it is not the normal one."""
    try:
        policy = os.sched_getscheduler(int(key.rsplit("/", 1)[1]))
    except (OSError, ValueError):
        return key
    return key + {os.SCHED_IDLE: " [idle]", os.SCHED_BATCH: " [batch]"}.get(policy, "")


def _x_server_cpu() -> float | None:
    """CPU seconds of the X server serving ``DISPLAY`` (Linux /proc), if one is found."""
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            with open(f"/proc/{pid}/comm") as fh:
                if fh.read().strip() not in ("Xvfb", "Xorg", "X"):
                    continue
            with open(f"/proc/{pid}/schedstat") as fh:
                return int(fh.read().split()[0]) * 1e-9
        except OSError:
            continue
    return None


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

    from savo_gui.gui import main_window, plots, run_panel, view3d, vtk_widget

    times: dict[str, list[float]] = {}
    targets = [
        (main_window.MainWindow, "_on_update"),
        (view3d.TreeView3D, "_render_now"),
        (view3d.TreeView3D, "set_tree_mesh"),
        (plots.LivePlots, "_tick"),
        (plots.LivePlots, "append"),
        (run_panel.RunPanel, "show_report"),
        (rwi.QVTKRenderWindowInteractor, "paintGL"),
        (vtk_widget.NativeInteractor, "paintEvent"),
        (vtk_widget.NativeInteractor, "resizeEvent"),
        (plots._PlotView, "paintEvent"),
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
