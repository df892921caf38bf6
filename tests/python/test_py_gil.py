"""The GIL is released while geloc reads, decodes and solves: another Python thread keeps
running during the native call.

Method (deterministic, independent of machine load): the switch interval is raised to 1000 s,
so a thread that holds the GIL is never forced to hand it over; a background thread counts
ticks (`time.sleep` between ticks lets the main thread take the GIL back). The main thread
reads the tick counter, makes one native call, reads the counter again without releasing the
GIL in between. Ticks can only happen while the native call has released the GIL: a call
that holds it gives exactly 0 (the pure-Python control below), one that releases it gives
many. Timing ("threads run faster than serial") is deliberately not used: on a loaded 2-core
machine it cannot fail or pass reliably.
"""

import sys
import threading
import time

import numpy as np
import pytest

geloc = pytest.importorskip("geloc")
from test_py_common import synthetic_set  # noqa: E402
from test_py_geometry import K, problem  # noqa: E402

MIN_TICKS = 20
MAX_SECONDS = 20.0


class Ticker:
    """A background thread incrementing `n` as fast as the GIL lets it."""

    def __init__(self):
        self.n = 0
        self._stop = False
        self._t = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop:
            self.n += 1
            time.sleep(0.0002)

    def __enter__(self):
        self._old = sys.getswitchinterval()
        self._t.start()
        while self.n < 5:  # sleeping releases the GIL: let the thread start
            time.sleep(0.01)
        sys.setswitchinterval(1000.0)
        # A GIL wait the ticker began under the old interval would still force one handover
        # when it times out: sleep (releasing the GIL) so that every later wait of the ticker
        # starts under the new interval.
        time.sleep(0.05)
        return self

    def __exit__(self, *exc):
        sys.setswitchinterval(self._old)
        self._stop = True
        self._t.join()


def ticks_during(call, min_ticks=MIN_TICKS, max_seconds=MAX_SECONDS):
    """Run `call()` repeatedly until the background thread ticked `min_ticks` times inside
    the calls (or `max_seconds` of calls passed); return (ticks inside calls, calls, seconds)."""
    inside, calls, spent = 0, 0, 0.0
    with Ticker() as t:
        while inside < min_ticks and spent < max_seconds:
            t0 = time.perf_counter()
            n0 = t.n
            call()
            n1 = t.n
            spent += time.perf_counter() - t0
            inside += n1 - n0
            calls += 1
    return inside, calls, spent


def test_control_a_gil_holding_call_lets_nothing_run():
    def python_loop():
        s = 0
        for i in range(300_000):
            s += i * i
        return s

    inside, calls, spent = ticks_during(python_loop, max_seconds=1.0)
    assert calls >= 2 and spent >= 1.0
    assert inside == 0, f"{inside} ticks inside GIL-holding calls: the method is broken"


def test_batch_read_and_decode_release_the_gil():
    manifest, _, _ = synthetic_set()
    reader = geloc.Reader(manifest)
    plan_pairs = [(i, i + 1) for i in range(len(reader) - 1)]
    for short in (384, 160):
        inside, calls, spent = ticks_during(lambda: reader.read_pairs(plan_pairs, short))
        assert inside >= MIN_TICKS, (short, inside, calls, spent)


def test_view_batch_read_releases_the_gil():
    manifest, _, _ = synthetic_set()
    reader = geloc.Reader(manifest)
    plan_pairs = [(i, i + 1) for i in range(len(reader) - 1)]
    inside, calls, spent = ticks_during(lambda: reader.read_view_batch(plan_pairs, 288))
    assert inside >= MIN_TICKS, (inside, calls, spent)


def test_single_pair_read_releases_the_gil():
    manifest, _, _ = synthetic_set()
    reader = geloc.Reader(manifest)
    inside, calls, spent = ticks_during(lambda: reader.pair(0, 1, 288))
    assert inside >= MIN_TICKS, (inside, calls, spent)


def test_opening_a_set_releases_the_gil():
    manifest, _, _ = synthetic_set()
    inside, calls, spent = ticks_during(lambda: geloc.Reader(manifest), min_ticks=5)
    assert inside >= 5, (inside, calls, spent)


def test_ransac_single_and_batch_release_the_gil():
    probs = [problem(s, n=600) for s in range(16)]
    pts, px, w = [p[0] for p in probs], [p[1] for p in probs], [p[2] for p in probs]
    for mode in ("paper", "robust"):
        batch = lambda: geloc.weighted_ransac_pnp(pts, px, [K] * 16, w, None, mode=mode)  # noqa: E731
        inside, calls, spent = ticks_during(batch)
        assert inside >= MIN_TICKS, (mode, inside, calls, spent)
        one = lambda: geloc.weighted_ransac_pnp(pts[0], px[0], K, w[0], None, mode=mode)  # noqa: E731
        inside, calls, spent = ticks_during(one)
        assert inside >= MIN_TICKS, (mode, inside, calls, spent)


def test_correspondences_release_the_gil():
    rng = np.random.default_rng(0)
    pts = rng.uniform([-2, -2, 2], [2, 2, 8], (200_000, 3))
    depth = np.full((480, 640), 5.0, np.float32)
    call = lambda: geloc.correspondences_3d2d(pts, K, np.eye(4), 640, 480, depth2=depth)  # noqa: E731
    inside, calls, spent = ticks_during(call)
    assert inside >= MIN_TICKS, (inside, calls, spent)
