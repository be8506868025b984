"""The geometric calibration of the facility (paper sections 5.1-5.2).

The projection model (`projection`: screen camera K_s, camera LoS), camera intrinsics
(`intrinsics`), jittered dot patterns (`patterns`), their acquisition to a session directory
(`acquisition`), the association of dots to spots (`association`), the polynomial error model and
its inverse (`error_model`), residual statistics (`statistics`), the whole procedure
(`pipeline`), the calibration file (`calibration_file`) and its report figures (`report`).

May import: `errors`, `storage`, `preliminary`, `imaging`.
"""
