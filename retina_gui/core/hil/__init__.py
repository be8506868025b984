"""Hardware-in-the-loop applications (paper section 6).

Scenes on the screen (`scenes`: star fields, Moon discs and their limb ellipses), their
measurement on the camera frame (`stars`: the stars the facility shows, compensated, and each
star's centroid error; `limb`: the limb fit of optical navigation), one scene shown and measured
as the compensation preview does (`preview`), and campaigns of many frames with their truth
(`campaign`).

May import: `errors`, `storage`, `preliminary`, `imaging`, `calibration`, `compensation`.
"""
