"""Worker helpers of the calibration wizard and the compensation panel."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from threadpoolctl import threadpool_limits

from retina_gui.ui.workers import Progress


def one_blas_thread(task: Callable[[Progress], Any]) -> Callable[[Progress], Any]:
    """`task` run with OpenBLAS on one thread: its spinning helper threads starve the GUI thread
    on a busy machine and make the wizard's small least-squares fits ten times slower."""

    def run(progress: Progress) -> Any:
        with threadpool_limits(limits=1, user_api="blas"):
            return task(progress)

    return run
