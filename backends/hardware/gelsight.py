"""The GelSight camera: frames from an OpenCV capture, tracked into marker fields.

The source is a device index (a live GelSight Mini is a UVC camera: "0", "/dev/video2") or a
video file, which replays a recording as if it were the camera. `GelSight` owns a
`MarkerTracker`; the first frame (or the one given to `set_reference`, taken with nothing
touching the gel) is the reference. A live camera is read by a background thread that
tracks every frame, so the tracker never skips the small frame-to-frame steps it relies on
and `read()` returns the latest field at once (the robot's timing loop never waits for a
frame); a file is read one frame per `read()`.
"""

from __future__ import annotations

import contextlib
import threading
import time
from pathlib import Path

import cv2
import numpy as np

from backends.base import BackendError, TactileReading
from backends.hardware.tracker import MarkerTracker, TrackerError


class CameraError(BackendError):
    """A camera that cannot be opened or stops giving frames."""


def open_capture(source: str | int) -> tuple[cv2.VideoCapture, bool]:
    """Open a device index, device path or video file; returns (capture, is_live)."""
    live = isinstance(source, int) or str(source).isdigit() or str(source).startswith("/dev/")
    if not live and not Path(str(source)).is_file():
        raise CameraError(f"video {source} does not exist")
    arg: str | int = int(source) if str(source).isdigit() else str(source)
    cap = cv2.VideoCapture(arg)
    if not cap.isOpened():
        raise CameraError(f"cannot open {'camera' if live else 'video'} {source}")
    return cap, live


def require_frames(capture: cv2.VideoCapture, source: str | int, live: bool) -> None:
    """Refuse a camera that opens but gives no frame (before the robot moves); a video file
    is rewound, so its first frame is still the first that is read."""
    ok, frame = capture.read()
    if not ok or frame is None:
        capture.release()
        raise CameraError(f"{'camera' if live else 'video'} {source} gives no frames")
    if not live:
        capture.set(cv2.CAP_PROP_POS_FRAMES, 0)


class GelSight:
    """A tactile camera that yields marker displacement fields."""

    def __init__(
        self,
        source: str | int,
        rows: int = 8,
        cols: int = 10,
        dot_diameter_px: float = 11.0,
        threaded: bool | None = None,
    ) -> None:
        self.source = source
        self.capture, live = open_capture(source)
        require_frames(self.capture, source, live)
        self.tracker = MarkerTracker(rows, cols, dot_diameter_px=dot_diameter_px)
        self.threaded = live if threaded is None else threaded
        self._lock = threading.Lock()
        self._latest: tuple[float, np.ndarray, np.ndarray] | None = None
        self._error: Exception | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if self.threaded:
            self._thread = threading.Thread(target=self._run, name="gelsight", daemon=True)
            self._thread.start()

    def _grab(self) -> np.ndarray:
        ok, frame = self.capture.read()
        if not ok or frame is None:
            raise CameraError(f"no frame from {self.source}")
        return frame

    def _track(self, frame: np.ndarray) -> None:
        try:
            self.tracker.update(frame)
        except TrackerError as exc:
            raise CameraError(f"{self.source}: {exc}") from None
        with self._lock:
            self._latest = (time.monotonic(), frame, self.tracker.field())

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self._track(self._grab())
            except Exception as exc:  # surfaced by the next read()
                self._error = exc
                return

    def set_reference(self, frame: np.ndarray | None = None) -> None:
        """Take the undeformed reference: `frame`, or the next frame from the camera."""
        with self._lock:
            self.tracker.set_reference(self._grab() if frame is None else frame)

    def read(self, timeout_s: float = 1.0) -> TactileReading:
        """The field of the latest frame (threaded) or of the next frame (file)."""
        if not self.threaded:
            self._track(self._grab())
        else:
            deadline = time.monotonic() + timeout_s
            while self._latest is None and self._error is None:
                if time.monotonic() > deadline:
                    raise CameraError(f"no frame from {self.source} within {timeout_s} s")
                time.sleep(0.005)
        if self._error is not None:
            raise (
                self._error
                if isinstance(self._error, CameraError)
                else CameraError(f"{self.source}: {self._error}")
            )
        with self._lock:
            assert self._latest is not None
            _, frame, field = self._latest
        return TactileReading(field=field.copy(), frame=frame)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        with contextlib.suppress(Exception):
            self.capture.release()
