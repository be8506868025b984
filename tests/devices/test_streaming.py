"""The camera stream keeps a free-running sensor's cadence: late grabs made up, stalls not."""

import threading
import time

import numpy as np

from hardware.base import Frame
from hardware.streaming import FrameStream

PERIOD_S = 0.05


def stream_starts(durations_s: list[float]) -> np.ndarray:
    """The start times of grabs taking these durations, streamed at PERIOD_S."""
    starts, done = [], threading.Event()

    def grab() -> Frame:
        starts.append(time.monotonic())
        time.sleep(durations_s[min(len(starts), len(durations_s)) - 1])
        if len(starts) == len(durations_s):
            done.set()
        return Frame(np.zeros((2, 2), np.uint16), 0.0, 1.0, 0.0, len(starts), 12)

    stream = FrameStream(grab, lambda _frame: None, PERIOD_S)
    assert done.wait(10.0)
    stream.stop()
    return np.array(starts[: len(durations_s)]) - starts[0]


def test_grabs_that_overrun_now_and_then_keep_the_camera_rate():
    # every third grab takes 1.4 periods, the others 0.6: 0.87 of a period on average
    durations = [0.03, 0.03, 0.07] * 10
    starts = stream_starts(durations)
    rate = (len(starts) - 1) / starts[-1]
    assert abs(rate - 1 / PERIOD_S) < 0.5  # 20 frames/s, not the 17 of waiting after each


def test_a_stall_is_not_made_up_in_a_burst():
    durations = [0.01, 0.01, 0.3] + [0.01] * 6
    gaps = np.diff(stream_starts(durations))
    assert 0.29 < gaps[2] < 0.34  # the stalled grab, the next one started at once after it
    assert np.all(gaps[3:] > 0.04)  # then the cadence again, no grab made up
