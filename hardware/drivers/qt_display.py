"""The real microdisplay: a borderless full-screen Qt window on a chosen screen, 1:1 pixels.

The window is refused unless the chosen screen has exactly the display's resolution in device
pixels; frames are drawn unscaled (the image carries the screen's device-pixel ratio, so HiDPI
scaling does not resample it) with smoothing off. PySide6 is imported inside functions only.
show() may be called from any thread: the repaint is queued to the GUI thread. The driver records
when the window drew each new frame (`last_swap_time`, Unix seconds like the cameras' frames; the
backing store goes to the compositor right after), and which one (`swapped_frame`, its
frame_counter): a latency measurement splits the display's share off with them.
"""

from __future__ import annotations

import functools
import os
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hardware.base import DeviceNotFoundError
from hardware.display_base import DisplayBase


@functools.cache
def _qt() -> tuple[Any, Any, Any, type]:
    from PySide6 import QtCore, QtGui, QtWidgets

    class FrameWindow(QtWidgets.QWidget):
        frame_ready = QtCore.Signal()

        def __init__(self) -> None:
            flags = QtCore.Qt.WindowType.FramelessWindowHint
            flags |= QtCore.Qt.WindowType.WindowStaysOnTopHint
            super().__init__(None, flags)
            self.image: Any = None
            self.pending: int | None = None  # the frame_counter of a frame not drawn yet
            self.on_drawn: Callable[[int, float], None] = lambda counter, when: None
            self.setCursor(QtCore.Qt.CursorShape.BlankCursor)
            self.frame_ready.connect(self.update)  # queued when emitted from another thread

        def paintEvent(self, event: Any) -> None:  # noqa: N802 - Qt's name
            painter = QtGui.QPainter(self)
            painter.fillRect(self.rect(), QtCore.Qt.GlobalColor.black)
            if self.image is not None:
                painter.setRenderHint(QtGui.QPainter.RenderHint.SmoothPixmapTransform, False)
                painter.drawImage(QtCore.QPointF(0, 0), self.image)
            painter.end()
            counter, self.pending = self.pending, None
            if counter is not None:
                self.on_drawn(counter, time.time())

    return QtCore, QtGui, QtWidgets, FrameWindow


def no_display_server() -> str | None:
    """Why a Qt window cannot open here (None when it can be tried): on Linux with no platform
    chosen, Qt's xcb plugin aborts the process when neither X11 nor Wayland is reachable."""
    if sys.platform != "linux" or os.environ.get("QT_QPA_PLATFORM"):
        return None
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None
    return (
        "display: no display server to open the microdisplay's window on (neither DISPLAY nor "
        "WAYLAND_DISPLAY is set, as in an SSH session); run on the bench PC's desktop, or set "
        "DISPLAY to its session (e.g. DISPLAY=:0)"
    )


def _application(qt_widgets: Any) -> Any:
    """The running QApplication, or a new one when a display server is there to show it."""
    app = qt_widgets.QApplication.instance()
    if app is not None:
        return app
    reason = no_display_server()
    if reason is not None:
        raise DeviceNotFoundError(reason)
    return qt_widgets.QApplication([])


def _choose_screen(app: Any, screen: str | int) -> Any:
    screens = app.screens()
    names = ", ".join(f"{i}: {s.name()}" for i, s in enumerate(screens)) or "none"
    if isinstance(screen, int):
        if 0 <= screen < len(screens):
            return screens[screen]
    else:
        for candidate in screens:
            if candidate.name() == screen:
                return candidate
    raise DeviceNotFoundError(
        f"display: no screen {screen!r} (screens: {names}); connect the microdisplay or choose "
        "one of these by index or name"
    )


class QtDisplay(DisplayBase):
    def __init__(
        self,
        name: str,
        screen: str | int,
        width: int,
        height: int,
        pixel_pitch_mm: float,
        bit_depth: int,
        nominal_gamma: float,
    ) -> None:
        qt_core, qt_gui, qt_widgets, frame_window = _qt()
        chosen = _choose_screen(_application(qt_widgets), screen)
        ratio = chosen.devicePixelRatio()
        size = chosen.geometry().size()
        physical = (round(size.width() * ratio), round(size.height() * ratio))
        if physical != (width, height):
            raise DeviceNotFoundError(
                f"display '{name}': screen {chosen.name()!r} is {physical[0]}x{physical[1]} device "
                f"pixels, the microdisplay is {width}x{height}; refusing to show a scaled image. "
                "Choose the microdisplay's screen or set its native mode in the OS display settings"
            )
        super().__init__(name, width, height, pixel_pitch_mm, bit_depth, nominal_gamma)
        grey = qt_gui.QImage.Format
        self._format = grey.Format_Grayscale8 if bit_depth <= 8 else grey.Format_Grayscale16
        self._ratio, self._qt_gui = ratio, qt_gui
        self._swap_lock = threading.Lock()
        self.last_swap_time: float | None = None  # when the window last drew a new frame
        self.swapped_frame = 0  # the frame_counter of that frame
        self._window = frame_window()
        self._window.on_drawn = self._drawn
        self._window.setGeometry(chosen.geometry())
        self._window.showFullScreen()
        handle = self._window.windowHandle()
        if handle is not None:
            handle.setScreen(chosen)
        self.show(self._frame)

    def _present(self, frame: np.ndarray) -> None:
        image = self._qt_gui.QImage(
            frame.data, self.width, self.height, frame.strides[0], self._format
        ).copy()  # owns its pixels
        image.setDevicePixelRatio(self._ratio)  # drawn unscaled: one frame pixel per device pixel
        self._window.image = image
        self._window.pending = self.frame_counter + 1  # show() counts the frame once presented
        self._window.frame_ready.emit()

    def _drawn(self, counter: int, when: float) -> None:
        with self._swap_lock:
            self.swapped_frame, self.last_swap_time = counter, when

    def rendered(self) -> np.ndarray:
        """What the window draws, read back in device pixels (call from the GUI thread)."""
        image = self._window.grab().toImage()
        image = image.convertToFormat(self._format)
        array = np.frombuffer(image.constBits(), dtype=self._frame.dtype)
        stride = image.bytesPerLine() // self._frame.itemsize
        return array.reshape(image.height(), stride)[:, : image.width()].copy()

    def close(self) -> None:
        if not self._closed:
            self._window.close()
            self._window.deleteLater()
        super().close()
