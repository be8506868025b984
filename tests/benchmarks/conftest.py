"""The benchmarks' ratio to a baseline, measured inside one test so both share the machine's state.

`ratio_to_baseline(function, baseline, name)` times the two alternately, `rounds` times, takes
each one's minimum (the least disturbed run), writes both and their ratio into the benchmark's
extra_info (`ratio_to_baseline`, `min_s`, `baseline_min_s`, `baseline`) and lists the ratios
at the end of the run; `others` (name -> function) are timed in the same rounds and their
ratios go to extra_info["other_ratios"]. Run pinned to one core for the README's figures:
`taskset -c 0 pytest tests/benchmarks --benchmark-only`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import pytest

RATIOS = pytest.StashKey[list]()


def interleaved_min_s(functions: dict[str, Callable[[], object]], rounds: int) -> dict[str, float]:
    """The minimum time (s) of each function over `rounds` rounds of calling each in turn."""
    best = dict.fromkeys(functions, math.inf)
    for _ in range(rounds):
        for name, function in functions.items():
            start = time.perf_counter()
            function()
            best[name] = min(best[name], time.perf_counter() - start)
    return best


@pytest.fixture
def ratio_to_baseline(request, benchmark):
    def measure(
        function: Callable[[], object],
        baseline: Callable[[], object],
        name: str,
        rounds: int = 20,
        others: dict[str, Callable[[], object]] | None = None,
    ) -> float | None:
        if benchmark.disabled:
            return None
        others = others or {}
        times = interleaved_min_s({"function": function, "baseline": baseline, **others}, rounds)
        ratio = times["function"] / times["baseline"]
        benchmark.extra_info.update(
            baseline=name,
            min_s=times["function"],
            baseline_min_s=times["baseline"],
            ratio_to_baseline=ratio,
        )
        if others:
            benchmark.extra_info["other_ratios"] = {
                other: times["function"] / times[other] for other in others
            }
        request.config.stash.setdefault(RATIOS, []).append(
            (request.node.name, name, ratio, times["function"], times["baseline"])
        )
        return ratio

    return measure


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    ratios = config.stash.get(RATIOS, [])
    if not ratios:
        return
    terminalreporter.section("ratios to baselines (interleaved, min of N, same test)")
    for test, baseline, ratio, seconds, baseline_seconds in ratios:
        terminalreporter.write_line(
            f"{ratio:6.2f}x  {test}  ({seconds * 1e3:.2f} ms) vs {baseline} "
            f"({baseline_seconds * 1e3:.2f} ms)"
        )
