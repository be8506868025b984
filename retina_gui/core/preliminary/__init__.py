"""The preliminary (paraxial) design of the facility (paper sections 4.1-4.2).

Thin lenses and equivalent thick lenses between principal planes: the two-lens layout and its
magnification (`paraxial`), the camera pupil distance and ray heights that bound vignetting
(`vignetting`), multi-lens systems by ABCD matrices and the stage positions they give
(`lens_systems`), the feasibility map of (f_r, f_c) (`feasibility`), the camera envelope
(`envelope`) and their figures (`figures`).

May import: `errors`, `storage`.
"""
