"""Compensation of the facility errors with a calibration (paper sections 5.1 and 5.3-5.4).

Upstream pixelic remap of points and whole images (`pixelic`, `remap`), the sub-pixel three-pixel
split of point sources (`subpixel`), downstream correction of centroids and frames
(`downstream`), the validation of a calibration on never-seen targets through the bench
(`validation`) and the thermal drift study that repeats it (`thermal`, section 5.4); with a
measured radiometry, sources and images shown at the right flux (`radiometric`) and validated
on never-seen point sources and flat fields (`radiometric_validation`).

May import: `errors`, `storage`, `preliminary`, `imaging`, `calibration`, `radiometry`.
"""
