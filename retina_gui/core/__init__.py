"""Headless computations of the workbench (no Qt), one part per concern of the paper.

| part | paper | what it holds |
|---|---|---|
| `errors` | | `RetinaError`, the error every bad input to the core raises |
| `storage` | | versioned JSON documents, camera frames as TIFF, the session log |
| `preliminary` | 4.1-4.2 | the paraxial design: layout, vignetting, feasibility, envelope |
| `design` | 4.3 | the real-ray design: glasses, lenses, tracer, the traced facility, the search |
| `imaging` | 5.2 | the bench's display and camera at work: patterns, radiometry, exposure, spots |
| `calibration` | 5.1-5.2 | projection model, patterns, association, error model, the file |
| `radiometry` | 5.2 | the display's DN response, the panel's emission map, the camera's linearity |
| `compensation` | 5.3-5.4 | upstream and downstream compensation, validation, thermal drift |
| `alignment` | 4, 5.2 | stage targets against the design and alignment measured from a dot grid |
| `centring` | 4, 6.2 | the screen's image centred on the sensor by the screen mount's axes |
| `focusing` | 6.2 | the screen stage focused on the dot grid's spots |
| `tolerance` | 4.3, 5 | Monte Carlo trials of a design's twin under its mounting tolerances |
| `hil` | 6 | scenes, their measurement on camera frames, HIL campaigns, the real sky (`hil.sky`) |

Imports run down this order only, never up (tests/test_import_graph.py checks the graph):
design uses the preliminary design; calibration uses imaging and the paraxial model;
radiometry measures through a calibration; compensation uses calibration and radiometry; HIL
uses calibration, radiometry and compensation, never the reverse; centring and focusing use the
alignment's dot grid; the tolerance analysis sits beside HIL, using the design, the centring and the
calibration and compensation it grades; inside HIL, `hil.sky`
(catalogue, attitudes, reference star tracker, scoring) uses nothing else of HIL.
Below the core sits `hardware` (its protocols, `hardware.base`); above it the `cli` and the `ui`.
"""
