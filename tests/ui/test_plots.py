"""The shared plots: the error distribution names its series and IFoVs without covering them."""

import numpy as np

from retina_gui.ui.common.plots import ErrorDistributionPlot


def test_the_error_plot_keys_its_series_and_ifovs_in_the_title(qtbot):
    plot = ErrorDistributionPlot("compensation error")
    qtbot.addWidget(plot)
    rng = np.random.default_rng(3)
    errors = {
        "pixelic": np.abs(rng.normal(14, 5, 500)),
        "subpixel": np.abs(rng.normal(1, 0.4, 500)),
    }
    plot.show_errors(errors, 28.46, 36.21)
    for text in ("pixelic", "subpixel", "camera IFoV 28.5″", "screen IFoV 36.2″"):
        assert text in plot.key
    assert plot.getPlotItem().legend is None  # nothing drawn over the curves
    assert len(plot.curves) == 2  # one CDF per series, on the right-hand scale
    plot.show_errors({"subpixel": errors["subpixel"]})  # shown again: the key follows
    assert "pixelic" not in plot.key and "IFoV" not in plot.key


def test_the_error_axis_reads_plain_arcsec(qtbot):
    plot = ErrorDistributionPlot()
    qtbot.addWidget(plot)
    assert plot.getAxis("bottom").tickStrings([-1.0, 0.0, 1.0, 2.0], 1.0, 1.0) == [
        "0.1",
        "1",
        "10",
        "100",
    ]
