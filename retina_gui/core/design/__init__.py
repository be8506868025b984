"""The real-ray optical design of the facility (paper section 4.3).

Glass catalogues (`glass`), vendor lens files (`zemax`) and the lens catalogue (`catalog`,
`prescription`), a vectorised sequential tracer (`tracer`) and its analyses (`analysis`), the
traced facility (`facility`: screen -> relay -> collimator -> camera, placed and focused), the
lens configuration the lens panel edits (`configuration`: catalogue parts and thin lenses reduced
to equivalent lenses, the stage targets) and the low-aberration search (`search`).

May import: `errors`, `storage`, `preliminary`.
"""
