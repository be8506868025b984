"""GUI tests run offscreen with settings and app data in a throw-away directory."""

import os
import tempfile

_HOME = tempfile.mkdtemp(prefix="retina-ui-tests-")
os.environ["XDG_CONFIG_HOME"] = os.path.join(_HOME, "config")
os.environ["XDG_DATA_HOME"] = os.path.join(_HOME, "data")
os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
