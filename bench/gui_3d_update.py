"""How often can the 3-D view show a new 8192-node tree? (target: at least 5 per second)

Grows 4096-terminal trees (8192 nodes with the inlet) on the demo hemisphere and replaces the
view's tree ``--updates`` times with successive best trees, as the live anneal does: a worker
thread builds each mesh (tubes, level of detail, territory and order colours) while the GUI
thread swaps the previous one into the actors in place and renders it, the detail level
adapting to the render budget. Two trees: "hot", early in the paper's schedule (random
topology, long crossing segments: the most pixels to draw), and "annealed", quenched at low
temperature (short segments). Also reports full-detail (every vessel a tube) timings and the
process's memory over a second pass of the same updates (in place: nothing may accumulate).
The view shows what the window's does: the orientation cube and edge letters and the outlines
of the three slices through the root (``--bare``: neither, to see what they cost).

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


def _trees(demo, n_end: int, n: int, hot: bool) -> list:
    from savo_gui.core.annealer import Annealer
    from savo_gui.core.params import Params

    if hot:
        params = Params(n_end=n_end, steps=10**10)  # the paper's schedule, its start
    else:
        params = Params(n_end=n_end, steps=10**10, t_init=1e-3, t_final=1e-10)
    ann = Annealer(demo.tissue, demo.root_mm, params, seed=0)
    ann.run(3_000_000)
    out = []
    for _ in range(n):
        ann.run(20_000)
        out.append(ann.best_tree())
    return out


def _live(app, view, recipe, trees) -> tuple[float, list[int], list[float]]:
    """Updates per second with the mesh built in a worker thread, as the app does."""
    from savo_gui.gui.tree_geometry import max_live_level
    from savo_gui.gui.view3d import next_live_level

    max_level = max_live_level(trees[0].n_terminals[0])

    queue: list = []
    done = threading.Event()

    def worker():
        for tree in trees:
            while len(queue) > 1:  # the app's worker yields; it does not run ahead
                time.sleep(0.001)
            queue.append(recipe(tree, live=True))
        done.set()

    levels, renders = [], []
    shown = 0
    th = threading.Thread(target=worker)
    t0 = time.perf_counter()
    th.start()
    while not (done.is_set() and not queue):
        if queue:
            mesh, extras = queue.pop(0)
            view.set_tree_mesh(mesh)
            view._render_now()
            renders.append(view.last_render_ms)
            levels.append(extras["live_level"])
            recipe.live_level = next_live_level(
                extras["live_level"], view.tree_render_ms, view.tree_budget_ms, max_level
            )
            shown += 1
        app.processEvents()
        time.sleep(0.0005)
    th.join()
    return shown / (time.perf_counter() - t0), levels, renders


def _overlay_cost(view, n: int = 40) -> tuple[float, float, float]:
    """Median render ms with and without the orientation cube, letters and slice outlines,
    and the median of the paired differences: renders alternate, so a busy machine slows both
    alike."""
    on, off = [], []
    for _ in range(n):
        for shown, out in ((True, on), (False, off)):
            view.set_marker_shown(shown)
            view.set_slices_shown(shown)
            view._render_now()  # the toggle's own first render
            view._render_now()
            out.append(view.last_render_ms)
    view.set_marker_shown(True)
    view.set_slices_shown(True)
    diff = np.median(np.array(on) - np.array(off))
    return float(np.median(on)), float(np.median(off)), float(diff)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n-end", type=int, default=4096)
    ap.add_argument("--updates", type=int, default=40)
    ap.add_argument(
        "--passes", type=int, default=2, help="passes of --updates after the warm-up (memory)"
    )
    ap.add_argument(
        "--bare", action="store_true", help="no orientation cube, edge letters or slice outlines"
    )
    args = ap.parse_args(argv)
    os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(sys.argv[:1])
    from savo_gui.gui.tree_colours import MeshRecipe
    from savo_gui.gui.tree_geometry import live_detail
    from savo_gui.gui.view3d import RENDER_BUDGET_MS, TreeView3D
    from savo_gui.io.demo import load_demo

    demo = load_demo()
    view = TreeView3D()
    view.resize(700, 900)
    view.show()
    view.set_tissue(demo.tissue)
    view.set_root(demo.root_mm)
    view.set_camera("side")
    if args.bare:
        view.set_marker_shown(False)
        view.set_slices_shown(False)
    else:  # the slices through the root, as the window's slice views send them
        from savo_gui.gui.slicing import DisplayGrid, planes_for

        grid = DisplayGrid.for_volumes(demo.tissue, demo.angiogram)
        ijk = np.floor(grid.world_mm_to_voxel(demo.root_mm) + 0.5)
        view.set_slice_planes(
            {
                name: grid.voxel_to_world_mm(pl.outline_voxels(ijk[pl.normal]))
                for name, pl in planes_for(grid.shape, grid.affine).items()
            }
        )
    for _ in range(20):
        app.processEvents()
    bare = []
    for _ in range(15):
        view._render_now()
        bare.append(view.last_render_ms)
    w, h = view.plotter.window_size
    print(
        f"SAVO 3-D view update benchmark: {2 * args.n_end}-node trees on the demo hemisphere, "
        f"view {w}x{h} px, render budget {RENDER_BUDGET_MS:g} ms"
        + (" (bare: no orientation cube, letters or slice outlines)" if args.bare else "")
    )
    print(f"  the scene without a tree: render median {np.median(bare[5:]):.1f} ms")
    if not args.bare:
        on, off, diff = _overlay_cost(view)
        print(
            f"  orientation cube, letters and slice outlines, without a tree: render median "
            f"{on:.1f} ms with, {off:.1f} ms without (paired difference {diff:+.1f} ms)"
        )
    for hot in (True, False):
        trees = _trees(demo, args.n_end, args.updates, hot)
        label = "hot (paper schedule, early)" if hot else "annealed (quenched)"
        recipe = MeshRecipe(radius_scale=2.0)
        view.set_tree_mesh(recipe(trees[0], live=True)[0])
        view._render_now()
        if not args.bare:
            on, off, diff = _overlay_cost(view, 20)
            print(
                f"  {'hot' if hot else 'annealed'} tree, live detail: render median {on:.1f} ms "
                f"with the cube, letters and outlines, {off:.1f} ms without "
                f"(paired difference {diff:+.1f} ms)"
            )
        _live(app, view, recipe, trees)  # warm up (first-use allocations), settle the level
        rss = [_rss_mb()]
        rate, levels, renders = _live(app, view, recipe, trees)
        rss.append(_rss_mb())
        for _ in range(max(1, args.passes - 1)):  # a leak grows again, an allocator does not
            _live(app, view, recipe, trees)
            rss.append(_rss_mb())
        drss, drss3 = rss[1] - rss[0], rss[2] - rss[1]
        final = levels[-1]
        hide = live_detail(final)[1]
        builds = []
        for tree in trees[:5]:
            t0 = time.perf_counter()
            recipe(tree, live=True)
            builds.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        full, _ = recipe(trees[-1], live=False)
        t_full_build = time.perf_counter() - t0
        view.set_tree_mesh(full)
        view._render_now()
        view._render_now()
        print(
            f"  {label}: {rate:.1f} updates/s live (target >= 5/s -> "
            f"{'met' if rate >= 5 else 'NOT met'}); render median "
            f"{np.median(renders):.0f} ms, last 10 max {max(renders[-10:]):.0f} ms; detail level "
            f"{levels[0]} -> {final} (vessels feeding > {hide} terminals); mesh build "
            f"{1e3 * np.median(builds):.0f} ms in the worker; memory {drss:+.1f} MB over "
            f"{len(levels)} updates, then {drss3:+.1f} MB over {len(levels)} more"
        )
        print(
            f"      full detail (paused, pictures): build {1e3 * t_full_build:.0f} ms, render "
            f"{view.last_render_ms:.0f} ms"
        )
        if len(rss) > 3:
            print(
                f"      resident memory after each pass of {len(levels)} updates (MB): "
                + ", ".join(f"{r:.0f}" for r in rss)
            )
    print(f"  machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    view.close_plotter()
    return 0


if __name__ == "__main__":
    sys.exit(main())
