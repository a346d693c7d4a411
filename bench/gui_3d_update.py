"""How often can the 3-D view show a new 8192-node tree? (target: at least 5 per second)

Grows a 4096-terminal tree (8192 nodes with the inlet) on the demo hemisphere, then replaces
the view's tree ``--updates`` times with successive best trees, exactly as the live anneal
does: the mesh (tubes, level of detail, territory and order colours) is built where the
worker builds it, and the GUI thread swaps it into the actors and renders. Reports the time
of each part, the update rate, and the process's memory before and after (updates are in
place: nothing may accumulate).

    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1600x1000x24" \\
        .venv/bin/python bench/gui_3d_update.py
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time

import numpy as np


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n-end", type=int, default=4096)
    ap.add_argument("--updates", type=int, default=60)
    ap.add_argument(
        "--anneal-steps",
        type=int,
        default=3_000_000,
        help="steps before the first tree (a partly annealed tree)",
    )
    args = ap.parse_args(argv)
    os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(sys.argv[:1])
    from savo_gui.core.annealer import Annealer
    from savo_gui.core.params import Params
    from savo_gui.gui.tree_colours import MeshRecipe
    from savo_gui.gui.view3d import TreeView3D
    from savo_gui.io.demo import load_demo

    demo = load_demo()
    params = Params(n_end=args.n_end, steps=10**10)
    ann = Annealer(demo.tissue, demo.root_mm, params, seed=0)
    ann.run(args.anneal_steps)
    trees = []
    for _ in range(args.updates):
        ann.run(20_000)
        trees.append(ann.best_tree())
    n_nodes = trees[0].n_nodes

    view = TreeView3D()
    view.resize(700, 900)
    view.show()
    view.set_tissue(demo.tissue)
    view.set_root(demo.root_mm)
    view.set_camera("side")
    for _ in range(20):
        app.processEvents()
    recipe = MeshRecipe(radius_scale=2.0)

    results = {}
    for live in (True, False):
        build, gui = [], []
        view.set_tree_mesh(recipe(trees[0], live=live)[0])
        view._render_now()
        rss0 = _rss_mb()
        t_all = time.perf_counter()
        for tree in trees:
            t0 = time.perf_counter()
            mesh, _ = recipe(tree, live=live)  # worker-side work
            t1 = time.perf_counter()
            view.set_tree_mesh(mesh)  # GUI thread: swap in place, render
            view._render_now()
            app.processEvents()
            t2 = time.perf_counter()
            build.append(t1 - t0)
            gui.append(t2 - t1)
        total = time.perf_counter() - t_all
        results[live] = (np.array(build), np.array(gui), total, _rss_mb() - rss0)

    # the app's arrangement: the worker builds the next mesh while the GUI renders this one
    done = threading.Event()
    queue: list = []

    def worker():
        for tree in trees:
            queue.append(recipe(tree, live=True)[0])
        done.set()

    th = threading.Thread(target=worker)
    shown = 0
    t0 = time.perf_counter()
    th.start()
    while not (done.is_set() and not queue):
        if queue:
            view.set_tree_mesh(queue.pop(0))
            view._render_now()
            shown += 1
        app.processEvents()
        time.sleep(0.001)
    th.join()
    overlapped = shown / (time.perf_counter() - t0)

    print(
        f"SAVO 3-D view update benchmark: {n_nodes}-node tree on the demo hemisphere, "
        f"{args.updates} updates, view {view.plotter.window_size[0]}x"
        f"{view.plotter.window_size[1]} px"
    )
    for live, (build, gui, total, drss) in results.items():
        kind = "live (thin vessels as lines)" if live else "full tubes (paused / pictures)"
        print(
            f"  {kind}: mesh build {1e3 * np.median(build):.0f} ms (worker), swap + render "
            f"{1e3 * np.median(gui):.0f} ms median / {1e3 * gui.max():.0f} ms max (GUI "
            f"thread); sequential rate {len(build) / total:.1f}/s; memory change "
            f"{drss:+.1f} MB over {len(build)} updates"
        )
    print(
        f"  live, mesh built in a worker thread as the app does: {overlapped:.1f} updates/s "
        f"(target >= 5/s -> {'met' if overlapped >= 5 else 'NOT met'})"
    )
    print(f"  machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    view.close_plotter()
    return 0


if __name__ == "__main__":
    sys.exit(main())
