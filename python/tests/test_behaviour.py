"""The GIL is released during long calls, Ctrl-C raises KeyboardInterrupt, panics become errors."""

import os
import signal
import threading
import time

import numpy as np
import pytest

import lamina
from lamina import _lamina


def long_args(n=12000):
    r = np.random.default_rng(2)
    return r.uniform(-1, 1, (n, 3)), r.standard_normal((n, 3))


def test_gil_released_during_evaluate():
    """A second Python thread keeps running while evaluate computes: it ticks throughout."""
    x, f = long_args()
    ticks = []
    done = threading.Event()
    span = {}

    def work():
        span["t0"] = time.perf_counter()
        lamina.evaluate(x, f, kappa=10.0, backend="direct", threads=1)
        span["t1"] = time.perf_counter()
        done.set()

    th = threading.Thread(target=work)
    th.start()
    while not done.is_set():
        ticks.append(time.perf_counter())
        time.sleep(0.001)
    th.join()
    t0, t1 = span["t0"], span["t1"]
    assert t1 - t0 > 0.05, "the call was too short to tell"
    inside = [t for t in ticks if t0 + 0.2 * (t1 - t0) < t < t0 + 0.8 * (t1 - t0)]
    # with the GIL held, this thread could not tick at all in the middle of the call
    assert len(inside) >= 10, (len(inside), t1 - t0)


def test_gil_released_during_operator_apply_and_steady():
    x, f = long_args(8000)
    op = lamina.Operator(x, kappa=10.0, backend="direct", threads=1)
    scene = lamina.Scene().set("sheet.resolution", 6)
    for call in [lambda: op.apply(np.stack([f, f])), lambda: lamina.steady(scene, eigs=0, threads=1)]:
        count = [0]
        done = threading.Event()
        span = {}

        def work():
            span["t0"] = time.perf_counter()
            call()
            span["t1"] = time.perf_counter()
            done.set()

        th = threading.Thread(target=work)
        th.start()
        stamps = []
        while not done.is_set():
            count[0] += 1
            stamps.append(time.perf_counter())
            time.sleep(0.001)
        th.join()
        t0, t1 = span["t0"], span["t1"]
        mid = [t for t in stamps if t0 + 0.2 * (t1 - t0) < t < t0 + 0.8 * (t1 - t0)]
        assert len(mid) >= 5, (len(mid), t1 - t0)


class Interrupter:
    """Sends SIGINT to this process once `ready()` holds (polled every 10 ms), only while the
    call is still running, so that a call that ends early leaves no stray signal behind."""

    def __init__(self, ready):
        self.running = threading.Event()
        self.sent = False
        self.ready = ready
        self.thread = threading.Thread(target=self._wait, daemon=True)

    def _wait(self):
        self.running.wait()
        while self.running.is_set():
            if self.ready():
                if self.running.is_set():
                    self.sent = True
                    os.kill(os.getpid(), signal.SIGINT)
                return
            time.sleep(0.01)

    def __enter__(self):
        # Python's own Ctrl-C handler, also where the process started with SIGINT ignored (a
        # command started in the background by a non-interactive shell, `nohup ... &`): there
        # Python keeps it ignored, and the signal would never reach the call
        self.previous = signal.signal(signal.SIGINT, signal.default_int_handler)
        self.running.set()
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.running.clear()
        self.thread.join()
        signal.signal(signal.SIGINT, self.previous)
        return False


def after(seconds):
    t0 = time.perf_counter()
    return lambda: time.perf_counter() - t0 > seconds


main_only = pytest.mark.skipif(
    threading.current_thread() is not threading.main_thread(), reason="signals need the main thread"
)


@main_only
def test_ctrl_c_interrupts_evaluate():
    x, f = long_args(16000)
    start = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        with Interrupter(after(0.1)) as i:
            lamina.evaluate(x, f, kappa=10.0, backend="direct", threads=1)
    assert i.sent and time.perf_counter() - start > 0.1


@main_only
def test_ctrl_c_stops_steady_early():
    """Newton stops at its next step: sooner than the whole solve (the default 841-node disc:
    six Newton steps, each well above the 50 ms between two checks for Ctrl-C)."""
    scene = lamina.Scene()
    start = time.perf_counter()
    full = lamina.steady(scene, eigs=0, threads=1)
    t_full = time.perf_counter() - start
    assert full.converged and full.newton_steps >= 3
    start = time.perf_counter()
    with pytest.raises(KeyboardInterrupt, match="lamina.steady interrupted"):
        with Interrupter(after(0.1 * t_full)) as i:
            lamina.steady(scene, eigs=0, threads=1)
    assert i.sent and time.perf_counter() - start < 0.9 * t_full


@main_only
def test_ctrl_c_leaves_run_resumable(tmp_path):
    import json

    scene = lamina.Scene().set("sheet.resolution", 6).set("stop.t_max", 2.0).set("output.checkpoint_every", 0.05)
    full = lamina.run(scene, out=tmp_path / "full")
    out = tmp_path / "run"
    # once the run has written its first periodic checkpoint, well before its end
    with pytest.raises(KeyboardInterrupt, match="resume=True"):
        with Interrupter(lambda: (out / "checkpoint.json").exists()) as i:
            lamina.run(scene, out=out)
    assert i.sent
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "interrupted" and manifest["t"] < 2.0
    resumed = lamina.run(scene, out=out, resume=True)
    assert resumed.outcome == full.outcome
    assert np.array_equal(resumed.x, full.x)


@pytest.mark.parametrize("long", [False, True])
def test_panic_becomes_runtime_error(long):
    with pytest.raises(RuntimeError, match="internal error in lamina.*deliberate test panic"):
        _lamina._panic_for_test(long)
    # and the module still works afterwards
    assert lamina.evaluate(np.zeros((1, 3)), np.ones((1, 3)), kappa=1.0).shape == (1, 3)


def test_output_owns_rust_buffer_no_copy():
    """The result is a view of the Rust buffer handed to numpy (base object), not a copy."""
    u = lamina.evaluate(np.zeros((4, 3)), np.ones((4, 3)), kappa=1.0)
    assert u.flags["C_CONTIGUOUS"] and u.flags["WRITEABLE"] and u.base is not None
