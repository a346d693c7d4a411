"""What one draw of the live plots costs: a full render and a blit of every plot.

Feeds the live plots the reports of a short demo anneal (64 terminals), lays them out at the
Anneal dock's default width (``--size``: the plots widget's width x height), and times, for
each plot, ``--repeat`` full renders (axes, ticks, labels, legend) and blits (the lines on the
saved background) as the plot thread does them; medians, in CPU time of the drawing thread
(less sensitive than wall time to other work on the cores) and wall time.

    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1920x1080x24" \\
        .venv/bin/python bench/plot_render.py
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time


def _median_ms(fn, repeat: int) -> tuple[float, float]:
    cpu, wall = [], []
    for _ in range(repeat):
        c0, w0 = time.thread_time(), time.perf_counter()
        fn()
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - w0)
    return 1e3 * statistics.median(cpu), 1e3 * statistics.median(wall)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", default="238x900", help="the plots widget's size, px (WxH)")
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--reports", type=int, default=100, help="chunk reports plotted")
    args = ap.parse_args(argv)
    from PySide6.QtWidgets import QApplication

    from savo_gui.core.annealer import Annealer
    from savo_gui.core.params import preset
    from savo_gui.gui.plots import LivePlots, _Job
    from savo_gui.io.demo import load_demo

    app = QApplication.instance() or QApplication(sys.argv[:1])
    demo = load_demo()
    params = preset("quick-preview").replace(n_end=64, steps=4_000 * args.reports * 2)
    ann = Annealer(demo.tissue, demo.root_mm, params, seed=0)
    reports = [ann.run(4_000) for _ in range(args.reports)]
    plots = LivePlots(interval_ms=10_000)
    plots.resize(*(int(v) for v in args.size.split("x")))
    plots.show()
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < 0.5:
        app.processEvents()
        time.sleep(0.01)
    for r in reports:
        plots.append(r)
    plots._tick()
    plots.wait_drawn()
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    total_full = total_blit = 0.0
    for i, plot in enumerate(plots.canvases):
        total = plots.tissue_voxels if plot.right is not None else None
        job = _Job(dict(plots._data[i]), plots.views[i].size_px(), True, plots.xlim(),
                   plots._ylabel[i], total)  # fmt: skip
        blit = _Job(job.data, job.size_px, False, job.xlim, job.ylabel, job.total)
        plot.render(job)
        full_cpu, full_wall = _median_ms(lambda j=job, p=plot: p.render(j), args.repeat)
        blit_cpu, blit_wall = _median_ms(lambda j=blit, p=plot: p.render(j), args.repeat)
        total_full += full_cpu
        total_blit += blit_cpu
        print(
            f"{plot.ax.get_title():32s} {job.size_px[0]}x{job.size_px[1]} px: full "
            f"{full_cpu:5.1f} ms CPU ({full_wall:5.1f} wall), blit {blit_cpu:4.2f} ms CPU "
            f"({blit_wall:4.2f} wall)"
        )
    print(
        f"all {len(plots.canvases)} plots: full {total_full:.1f} ms CPU, blit {total_blit:.2f} ms"
    )
    plots.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
