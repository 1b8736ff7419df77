"""Wall-clock measurements shared by the benchmarks and the solvers' self-timing."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable


def threads_speedup(make: Callable[[], Callable[[], object]], n: int = 10, repeat: int = 15) -> dict:
    """2n calls of make()'s solve function one after the other vs n on each of two threads at once (each
    thread with its own solve function from `make`); best of `repeat` rounds (spread over seconds, so a burst of
    other load on a shared host does not decide it); ratio and CPU/wall of the threaded round."""
    solves = [make(), make()]

    def run(i: int, count: int) -> None:
        for _ in range(count):
            solves[i]()

    def two_threads() -> None:
        threads = [threading.Thread(target=run, args=(i, n)) for i in range(2)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()

    two_threads()  # warm up
    sequential = parallel = float("inf")
    cpu = 0.0
    for _ in range(repeat):
        start = time.perf_counter()
        run(0, n)
        run(1, n)
        sequential = min(sequential, time.perf_counter() - start)
        start, cpu0 = time.perf_counter(), time.process_time()
        two_threads()
        wall = time.perf_counter() - start
        if wall < parallel:
            parallel, cpu = wall, (time.process_time() - cpu0) / wall
    return {"speedup": sequential / parallel, "sequential_ms": 1e3 * sequential / (2 * n),
            "threaded_ms": 1e3 * parallel / (2 * n), "cpu_per_wall": cpu, "solves": 2 * n}
