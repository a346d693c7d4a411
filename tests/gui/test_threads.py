"""Thread priorities and the render gate: what keeps the anneal and the plot thread out of the
3-D view's renders (docs/gui.md, "The window stays responsive")."""

from __future__ import annotations

import os
import sys
import threading
import time
from types import SimpleNamespace

import pytest
from gui_helpers import BusyHelper

from savo_gui.gui.anneal_worker import AnnealJob, anneal_updates
from savo_gui.gui.threads import RenderGate, background_priority, lower_thread_priority

linux_only = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="per-thread scheduling is Linux's"
)


def _in_thread(fn):
    out = []
    t = threading.Thread(target=lambda: out.append(fn()))
    t.start()
    t.join(10)
    return out[0]


def _sched(tid=None):
    tid = threading.get_native_id() if tid is None else tid
    return os.sched_getscheduler(tid), os.getpriority(os.PRIO_PROCESS, tid)


@linux_only
@pytest.mark.parametrize(("policy", "cls"), [("batch", "SCHED_BATCH"), ("idle", "SCHED_IDLE")])
def test_the_scheduling_class_is_set_for_the_calling_thread_only(policy, cls):
    main = _sched(os.getpid())

    def body():
        ok = lower_thread_priority(4, policy)
        return ok, _sched()

    ok, (got, nice) = _in_thread(body)
    assert ok
    assert got == getattr(os, cls)
    assert nice == min(19, main[1] + 4)
    assert _sched(os.getpid()) == main  # the GUI thread keeps its class and niceness


def test_an_unknown_scheduling_class_is_refused():
    with pytest.raises(ValueError, match="policy"):
        lower_thread_priority(4, "realtime")


@linux_only
def test_the_anneal_thread_is_not_starved_by_a_busy_machine():
    """The anneal goes on while other programs keep every core busy (an ensemble in another
    terminal): with the shipped niceness and class it still gets its share of a core (about
    10 % against programs at niceness 0); in the idle class it would get almost nothing."""
    import subprocess

    from savo_gui.gui import anneal_worker

    hogs = [
        subprocess.Popen([sys.executable, "-c", "while True: pass"])
        for _ in range(os.cpu_count() or 2)
    ]
    try:
        time.sleep(0.3)

        def body():
            with background_priority(anneal_worker.WORKER_NICE, anneal_worker.WORKER_POLICY):
                t_end = time.perf_counter() + 3.0
                while time.perf_counter() < t_end:
                    sum(range(1000))
                return time.thread_time()

        cpu = _in_thread(body)
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    assert cpu > 0.05, f"the anneal's thread got {cpu:.3f} s of CPU in 3 s"


@linux_only
def test_background_priority_restores_the_thread_as_it_came_where_allowed():
    def body():
        before = _sched()
        with background_priority(6, "batch") as lowered:
            inside = _sched()
        return before, lowered, inside, _sched()

    before, lowered, inside, after = _in_thread(body)
    assert lowered and inside[0] == os.SCHED_BATCH and inside[1] == min(19, before[1] + 6)
    if os.geteuid() == 0:  # raising a thread back needs the privilege (RLIMIT_NICE)
        assert after == before
    else:
        assert after in (before, inside)


def test_a_held_gate_keeps_helpers_from_starting_work_until_released():
    gate = RenderGate()
    gate.hold()
    started = threading.Event()

    def helper():
        with gate.work(timeout_s=10.0):
            started.set()

    t = threading.Thread(target=helper)
    t.start()
    assert not started.wait(0.3)  # held: the helper waits
    assert not gate.busy
    gate.release()
    assert started.wait(5.0)
    t.join(5)
    assert not gate.busy and not gate.held


def test_the_gate_says_busy_while_a_helper_is_inside_a_unit_of_work():
    gate = RenderGate()
    helper = BusyHelper(gate).start()
    gate.hold()  # a render wants the cores: the unit already begun goes on
    assert gate.busy
    helper.finish()
    assert not gate.busy
    gate.release()


def test_a_gate_never_released_holds_a_helper_only_for_its_timeout():
    gate = RenderGate()
    gate.hold()
    t0 = time.perf_counter()
    with gate.work(timeout_s=0.2):
        waited = time.perf_counter() - t0
    assert 0.15 <= waited < 2.0


class _FakeAnnealer:
    """Enough of an Annealer for the worker's protocol: chunks, a best tree, never done."""

    def __init__(self):
        self.step = 0
        self.done = False
        self.params = SimpleNamespace(checkpoint_every_steps=10**12)

    def run(self, n):
        self.step += n
        return SimpleNamespace(seconds=0.001, step=self.step, done=False, best_step=self.step)

    def best_tree(self):
        return SimpleNamespace(step=self.step)


def _tree_job(gate=None):
    return AnnealJob(make_run=lambda: (_FakeAnnealer(), None), tree_seconds=0.0, gate=gate, nice=0)


def _first_tree(gen):
    assert next(gen).phase == "starting"
    upd = gen.send(None)
    while upd.tree is None:
        upd = gen.send(None)
    return upd


def test_the_worker_hands_over_trees_not_meshes():
    """Building a mesh took a tenth of the anneal's time in its own thread: the worker now
    yields the best tree and goes on; the window's mesh thread builds it."""
    gen = anneal_updates(_tree_job())
    upd = _first_tree(gen)
    assert upd.tree.step == upd.report.step
    assert not hasattr(upd, "mesh")
    gen.close()


def test_no_chunk_runs_while_the_3d_view_renders():
    """The render gate: while the GUI holds it (a render under way), the anneal starts no new
    chunk; released, the chunk runs at once."""
    gate = RenderGate()
    gen = anneal_updates(_tree_job(gate))
    _first_tree(gen)
    gate.hold()
    resumed = threading.Event()

    def go_on():
        gen.send(None)  # the next chunk: only once the gate is released
        resumed.set()

    t = threading.Thread(target=go_on)
    t.start()
    assert not resumed.wait(0.3)
    gate.release()
    assert resumed.wait(5.0)
    t.join(5)
    gen.close()


def test_a_gui_that_never_releases_the_gate_holds_the_anneal_only_briefly():
    gate = RenderGate()
    gen = anneal_updates(_tree_job(gate))
    _first_tree(gen)
    gate.hold()
    t0 = time.perf_counter()
    gen.send(None)
    assert 0.3 <= time.perf_counter() - t0 < 5.0  # RenderGate.work's timeout (0.5 s)
    gen.close()


def test_a_render_waits_for_the_chunk_under_way():
    """While a chunk runs, the gate reports a helper busy (the view waits before rendering)."""
    gate = RenderGate()
    seen = []

    class Slow(_FakeAnnealer):
        def run(self, n):
            seen.append(gate.busy)
            return super().run(n)

    job = AnnealJob(make_run=lambda: (Slow(), None), tree_seconds=0.0, gate=gate, nice=0)
    gen = anneal_updates(job)
    _first_tree(gen)
    gen.send(None)
    assert seen and all(seen)
    assert not gate.busy  # between chunks
    gen.close()
