"""The GIL is released during fits, sweeps, solves and simulations: Python threads run on."""

import sys
import threading
import time

import numpy as np

import ltvkit
from conftest import random_system, trajectories


def longest_stall(call):
    """Runs `call` (one native call) in a thread while the main thread loops; returns the
    call's duration and the longest the loop went without running meanwhile. Holding the
    GIL, the call would stall the loop for its whole duration."""
    looping, finished = threading.Event(), threading.Event()
    span = []

    def work():
        looping.wait()
        span.append(time.perf_counter())
        try:
            call()
        finally:
            span.append(time.perf_counter())
            finished.set()

    worker = threading.Thread(target=work)
    worker.start()
    ticks = [time.perf_counter()]
    looping.set()
    while not finished.is_set():
        ticks.append(time.perf_counter())
    worker.join()
    begin, end = span
    ticks = [t for t in ticks if begin <= t <= end]
    gaps = [b - a for a, b in zip([begin, *ticks], [*ticks, end])]
    return end - begin, max(gaps)


def test_python_threads_run_while_ltvkit_computes(rng):
    a, b = random_system(rng, 20_000, 2, 1)
    short = ltvkit.Dataset(*trajectories(rng, a, b, 4))
    # Long enough that reducing it takes well over the 15 ms the check needs on a fast machine.
    long = ltvkit.Dataset(
        rng.standard_normal((24, 400_001, 2)), rng.standard_normal((24, 400_000, 1))
    )
    stats = ltvkit.CosmicStats.from_data(long)
    stats_model = stats.fit("cosmic", lambda_=0.1).model
    fine = {"plant": {"substeps": 400}}
    plant_model = ltvkit.paper.baseline("nld", "linearization", config=fine)
    big_a, big_b = rng.standard_normal((2_000_000, 2, 2)), rng.standard_normal((2_000_000, 2, 1))
    calls = {
        "fit": lambda: ltvkit.tv(short, lambda_=1e-3),
        "tune": lambda: ltvkit.tune("cosmic", short, short),
        "statistics": lambda: ltvkit.CosmicStats.from_data(long),
        "solve": lambda: stats.fit("cosmic", lambda_=0.1),
        "simulate": lambda: ltvkit.paper.simulate("nld", "train", trajectories=200),
        "study": lambda: ltvkit.paper.run(quick=True),
        "track": lambda: ltvkit.paper.track(plant_model, "nld", config=fine),
        "model": lambda: ltvkit.Model(big_a, big_b),
        "predict": lambda: stats_model.predict(np.zeros((64, 2)), np.zeros((64, 400_000, 1))),
    }
    # Thread switches at 0.1 ms instead of 5 ms, so that handing the GIL over between the
    # threads does not itself count as a long stall.
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    try:
        for name, call in calls.items():
            # A call holding the GIL stalls the loop every time; the scheduler of a busy
            # machine only now and then: the best of three tries decides.
            tries = [longest_stall(call) for _ in range(3)]
            duration, stall = min(tries, key=lambda t: t[1] / t[0])
            assert duration > 0.015, f"{name}: {duration:.3f} s is too short to tell"
            assert stall < 0.5 * duration, f"{name}: the loop stalled {stall:.3f} s of {duration:.3f} s"
    finally:
        sys.setswitchinterval(interval)
