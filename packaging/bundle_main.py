"""The bundle's one entry point: `retina-gui` starts the workbench, `retina` the command line
(the two executables of the bundle share this script, told apart by their name)."""

import os
import sys
from pathlib import Path

from retina_gui.core.storage.paths import cache_dir

# PyInstaller points matplotlib at a new temporary folder on every start, where it spends seconds
# indexing the fonts again: keep its cache with the workbench's
os.environ["MPLCONFIGDIR"] = str(cache_dir() / "matplotlib")

if Path(sys.executable).name.startswith("retina-gui"):
    from retina_gui.ui.app import main
else:
    from retina_gui.cli import main

sys.exit(main())
