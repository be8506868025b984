"""`retina-gui`: the workbench application (opens on the simulated bench by default).

retina-gui [--bench PROFILE] [--seed S]
retina-gui --screenshot FILE [--panel NAME]   # render one panel populated, save a PNG, exit
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from PySide6.QtCore import QDeadlineTimer, QEventLoop, QTimer
from PySide6.QtWidgets import QApplication

from hardware.base import HardwareError
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.atomic import atomic_path
from retina_gui.ui.common.error_reporting import install_excepthook, user_message
from retina_gui.ui.common.garbage import GuiThreadCollector
from retina_gui.ui.common.workers import share_the_gil_often
from retina_gui.ui.main_window import MainWindow, app_data_dir
from retina_gui.ui.panels import PANEL_MODULES

SCREENSHOT_SIZE = (1400, 900)
SCREENSHOT_TIMEOUT_MS = 60000


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="retina-gui", description="The RETINA workbench.")
    parser.add_argument("--bench", default="sim", help="bench profile to open (default: sim)")
    parser.add_argument("--seed", type=int, default=None, help="seed of the simulated bench")
    parser.add_argument(
        "--screenshot", type=Path, metavar="FILE", help="render the window to a PNG and exit"
    )
    parser.add_argument(
        "--panel", choices=list(PANEL_MODULES), help="panel to show (with --screenshot)"
    )
    return parser


def wait_until_idle(window: MainWindow, timeout_ms: int = SCREENSHOT_TIMEOUT_MS) -> bool:
    """Run the event loop until no panel has work pending (or the timeout passes)."""
    deadline = QDeadlineTimer(timeout_ms)
    loop = QEventLoop()
    runners = [panel.tasks for panel in window.panels.values()] + [window.tasks]

    def check() -> None:
        if not any(r.is_busy() for r in runners) or deadline.hasExpired():
            loop.quit()

    timer = QTimer()
    timer.setInterval(50)
    timer.timeout.connect(check)
    timer.start()
    loop.exec()
    timer.stop()
    return not any(r.is_busy() for r in runners)


def screenshot(window: MainWindow, path: Path, panel: str | None) -> None:
    """Show `panel` populated on the current bench and save the window as a PNG."""
    window.resize(*SCREENSHOT_SIZE)
    window.show()
    if panel is not None:
        window.show_panel(panel).populate()
    wait_until_idle(window)
    # A second round: populating one panel may start work in another (a picked design).
    QApplication.processEvents()
    wait_until_idle(window)
    for _ in range(5):
        QApplication.processEvents()
    with atomic_path(path) as temporary:
        if not window.grab().save(str(temporary), "PNG"):
            raise OSError(f"could not write the screenshot {path}")


def _configure_logging() -> None:
    directory = app_data_dir()
    directory.mkdir(parents=True, exist_ok=True)
    logging.basicConfig(
        level=logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        handlers=[logging.FileHandler(directory / "retina-gui.log"), logging.StreamHandler()],
    )


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.screenshot is not None:  # a screenshot needs no screen: it renders offscreen
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setOrganizationName("RETINA")
    app.setApplicationName("workbench")
    collector = GuiThreadCollector(app)
    share_the_gil_often()
    try:
        return _run(args, app)
    finally:
        collector.stop()


def _run(args: argparse.Namespace, app: QApplication) -> int:
    _configure_logging()
    install_excepthook()

    from hardware.profile import load_bench

    try:
        if args.screenshot is not None:
            window = MainWindow(
                bench=load_bench(args.bench, seed=args.seed), profile=args.bench, seed=args.seed
            )
            try:
                screenshot(window, args.screenshot, args.panel)
            except KeyError as error:
                print(f"retina-gui: {error.args[0]}", file=sys.stderr)
                return 2
            finally:
                window.shutdown()
            return 0
        window = MainWindow(profile=args.bench, seed=args.seed, log_dir=app_data_dir() / "logs")
    except (RetinaError, HardwareError, OSError) as error:
        print(f"retina-gui: {user_message(error)}", file=sys.stderr)
        return 2
    window.restore_layout()
    window.connect_bench(args.bench, args.seed)
    window.show()
    return app.exec()


if __name__ == "__main__":
    sys.exit(main())
