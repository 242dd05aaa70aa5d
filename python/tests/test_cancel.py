"""A Ctrl-C (SIGINT) during Rust work raises KeyboardInterrupt promptly: the calling
thread waits in slices and sets the work's cancellation flag, the work stops at its
next check, and the GIL was free meanwhile."""

import os
import signal
import threading
import time

import pytest

import formation

pytest.importorskip("pandas")  # sweeps and claim tables are DataFrames: `pip install "./python[test]"`

pytestmark = pytest.mark.skipif(os.name != "posix", reason="sends SIGINT to itself")


def interrupt_after(seconds: float) -> dict:
    sent = {}

    def fire():
        sent["at"] = time.perf_counter()
        os.kill(os.getpid(), signal.SIGINT)

    threading.Timer(seconds, fire).start()
    return sent


def test_ctrl_c_stops_a_long_simulation(sigint_raises):
    # 30,000 s of the dynamic loop: minutes of work.
    f = formation.load("examples/etsro-experiment1.formation")
    sent = interrupt_after(0.3)
    start = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        f.simulate(t_end=30000.0, output_step=10.0)
    stopped = time.perf_counter()
    assert "at" in sent, "the run ended before the signal"
    assert stopped - sent["at"] < 1.0, f"stopped {stopped - sent['at']:.3f} s after the signal"
    assert stopped - start < 2.0
    # The formation is usable afterwards.
    assert len(f.simulate(t_end=1.0)) > 0


def test_ctrl_c_stops_a_long_verify(sigint_raises):
    f = formation.load("examples/diamond-circle.formation")
    sent = interrupt_after(0.3)
    with pytest.raises(KeyboardInterrupt):
        f.verify(samples=5_000_000)
    assert "at" in sent and time.perf_counter() - sent["at"] < 1.0


def test_ctrl_c_stops_a_sweep(sigint_raises):
    f = formation.load("examples/etsro-experiment1.formation").with_settings(t_end=3000.0)
    sent = interrupt_after(0.3)
    with pytest.raises(KeyboardInterrupt):
        formation.sweep(f, {"k1": [1.0, 1.1, 1.2, 1.3]})
    assert "at" in sent and time.perf_counter() - sent["at"] < 1.0


def test_the_gil_is_released_during_rust_work():
    f = formation.load("examples/etsro-experiment1.formation")
    ticks = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.01)

    t = threading.Thread(target=count)
    t.start()
    start = time.perf_counter()
    f.simulate(t_end=300.0, output_step=1.0)
    took = time.perf_counter() - start
    stop.set()
    t.join()
    during = [x for x in ticks if start < x < start + took]
    # A thread holding the GIL for the whole run would allow no ticks.
    assert took < 0.05 or len(during) >= 0.3 * took / 0.01
