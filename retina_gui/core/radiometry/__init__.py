"""The bench's radiometry measured through the camera: the display's DN -> relative radiance
curve (`response`), the panel's per-pixel emission non-uniformity (`emission`), the camera's black
level and linearity, their measurement on a bench (`measure_response`, `measure_emission`) and
the radiometric file that stores them beside the calibration (`radiometric_file`).

May import: `errors`, `storage`, `preliminary`, `imaging`, `calibration`.
"""
