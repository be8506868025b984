import numpy as np
import pytest

from hardware.profile import load_bench


@pytest.fixture
def sim_bench():
    bench = load_bench("sim", seed=1)
    yield bench
    bench.close()


def lit_frame(bench, points_xy, dn=255):
    """A display frame with the given screen pixels (x, y) lit at dn."""
    frame = np.zeros((bench.display.height, bench.display.width), np.uint8)
    xy = np.asarray(points_xy, dtype=int)
    frame[xy[:, 1], xy[:, 0]] = dn
    return frame


def weighted_centroids(image, guesses_xy, dark, half=12):
    """Plain intensity-weighted centroids of dark-subtracted windows around each guess."""
    data = image.astype(np.float64) - dark
    out = []
    for x0, y0 in np.rint(guesses_xy).astype(int):
        window = data[y0 - half : y0 + half + 1, x0 - half : x0 + half + 1]
        rows, cols = np.mgrid[y0 - half : y0 + half + 1, x0 - half : x0 + half + 1]
        out.append([(window * cols).sum() / window.sum(), (window * rows).sum() / window.sum()])
    return np.array(out)


def second_moment(image, guess_xy, dark, half=40):
    data = image.astype(np.float64) - dark
    x0, y0 = np.rint(guess_xy).astype(int)
    window = data[y0 - half : y0 + half + 1, x0 - half : x0 + half + 1]
    rows, cols = np.mgrid[-half : half + 1, -half : half + 1]
    total = window.sum()
    cx, cy = (window * cols).sum() / total, (window * rows).sum() / total
    return (window * ((cols - cx) ** 2 + (rows - cy) ** 2)).sum() / total
