"""The live camera panel: the newest frame on a timer, levels, exposure, centroids, saving."""
