"""The cameras: frames from an OpenCV capture, read so that the control loop never waits.

A source is a stable device path (a GelSight Mini is a UVC camera: open it by
`/dev/v4l/by-id/...`, as gsrobotics does, since /dev/videoN numbers move between boots), a
device index, a video file (replayed one frame per read, in order: what tests need), or
"paced:FILE", a file replayed as a live camera: its read blocks until the next frame is due
at the file's rate, as a real camera's does (25-30 fps: ~33 ms a read). A live camera is
asked for the recipe's resolution, FPS, FOURCC and exposure, and refused if it does not
give them (V4L2 silently picks the nearest mode it has).

`LatestFrame` reads a live camera in its own thread and hands the loop the newest frame at
once; a file is read one frame per `read()`. `GelSight` is a `LatestFrame` whose thread
tracks every frame with its `MarkerTracker`, so the tracker never skips the small
frame-to-frame steps it relies on and `read()` returns the latest field at once; the first
frame (or the one given to `set_reference`, taken with nothing touching the gel) is the
reference.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from backends.base import BackendError, TactileReading
from backends.hardware.tracker import MarkerTracker, TrackerError


class CameraError(BackendError):
    """A camera that cannot be opened or stops giving frames."""


PACED = "paced:"
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CameraSettings:
    """What a live camera is asked for (and checked to give)."""

    width: int = 320
    height: int = 240
    fps: float = 25.0
    fourcc: str = "MJPG"
    exposure: float | None = None  # None: the camera's auto exposure
    crop: float = 0.0  # border cut from each side, fraction

    @classmethod
    def from_config(cls, config: Any) -> CameraSettings:
        return cls(
            width=config.camera_size[0],
            height=config.camera_size[1],
            fps=config.camera_fps,
            fourcc=config.camera_fourcc,
            exposure=config.camera_exposure,
            crop=config.camera_crop,
        )


class PacedVideo:
    """A video file that behaves as a live camera: `read()` blocks until the next frame is
    due at the file's frame rate and loops at the end; `set()` accepts any mode and changes
    nothing, as a V4L2 camera without that mode does."""

    def __init__(self, path: str, fps: float | None = None) -> None:
        self.path = path
        self._cap = cv2.VideoCapture(path)
        native = self._cap.get(cv2.CAP_PROP_FPS) if self._cap.isOpened() else 0.0
        self.fps = fps or (native if native and native > 0 else 30.0)
        self._due: float | None = None

    def isOpened(self) -> bool:  # noqa: N802 (OpenCV's name)
        return bool(self._cap.isOpened())

    def read(self) -> tuple[bool, np.ndarray | None]:
        now = time.monotonic()
        if self._due is not None and now < self._due:
            time.sleep(self._due - now)  # the sensor has not exposed the next frame yet
        self._due = max(now, self._due or now) + 1.0 / self.fps
        ok, frame = self._cap.read()
        if not ok:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            ok, frame = self._cap.read()
        return ok, frame

    def set(self, prop: int, value: float) -> bool:
        return True

    def get(self, prop: int) -> float:
        if prop == cv2.CAP_PROP_FPS:
            return self.fps
        if prop == cv2.CAP_PROP_FOURCC:
            return float(_fourcc("MJPG"))
        return float(self._cap.get(prop))

    def release(self) -> None:
        self._cap.release()


def _fourcc(text: str) -> int:
    return sum(ord(c) << (8 * k) for k, c in enumerate(text[:4]))


def _fourcc_text(value: float) -> str:
    code = int(value)
    return "".join(chr((code >> (8 * k)) & 0xFF) for k in range(4))


def apply_settings(capture: Any, source: str | int, settings: CameraSettings) -> None:
    """Ask a live camera for the settings, then read back what it gives: refuse the camera
    if the resolution, FPS or FOURCC differ (the tracker's pitch and the loop's timing
    depend on them)."""
    capture.set(cv2.CAP_PROP_FOURCC, _fourcc(settings.fourcc))
    capture.set(cv2.CAP_PROP_FRAME_WIDTH, settings.width)
    capture.set(cv2.CAP_PROP_FRAME_HEIGHT, settings.height)
    capture.set(cv2.CAP_PROP_FPS, settings.fps)
    if settings.exposure is not None:
        capture.set(cv2.CAP_PROP_AUTO_EXPOSURE, 1)  # V4L2: 1 = manual
        capture.set(cv2.CAP_PROP_EXPOSURE, settings.exposure)
    got = (
        int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
        int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
        float(capture.get(cv2.CAP_PROP_FPS)),
        _fourcc_text(capture.get(cv2.CAP_PROP_FOURCC)),
    )
    want = (settings.width, settings.height, settings.fps, settings.fourcc)
    if got[:2] != want[:2] or abs(got[2] - want[2]) > 0.5 or got[3] != want[3]:
        capture.release()
        raise CameraError(
            f"camera {source} gives {got[0]}x{got[1]} at {got[2]:g} fps {got[3]}; the recipe "
            f"asks {want[0]}x{want[1]} at {want[2]:g} fps {want[3]} (camera_size, camera_fps, "
            "camera_fourcc: `v4l2-ctl --list-formats-ext` lists the modes it has)"
        )


def open_capture(source: str | int, settings: CameraSettings | None = None) -> tuple[Any, bool]:
    """Open a device index, device path, video file or paced file; returns (capture, live).
    A live camera is given `settings` (and checked) when they are passed."""
    text = str(source)
    if text.startswith(PACED):
        path = text[len(PACED) :]
        if not Path(path).is_file():
            raise CameraError(f"video {path} does not exist")
        paced = PacedVideo(path)
        if not paced.isOpened():
            raise CameraError(f"cannot open video {path}")
        if settings is not None:
            apply_settings(paced, source, settings)
        return paced, True
    live = isinstance(source, int) or text.isdigit() or text.startswith("/dev/")
    if not live and not Path(text).is_file():
        raise CameraError(f"video {source} does not exist")
    if live and (isinstance(source, int) or text.isdigit()):
        log.warning("camera %s opened by index: /dev/v4l/by-id/... stays the same camera", text)
    arg: str | int = int(text) if text.isdigit() else text
    cap = cv2.VideoCapture(arg)
    if not cap.isOpened():
        raise CameraError(f"cannot open {'camera' if live else 'video'} {source}")
    if live and settings is not None:
        apply_settings(cap, source, settings)
    return cap, live


class LatestFrame:
    """A camera whose frames are read in their own thread: `read()` returns the newest at
    once, so the 100 Hz loop never waits ~33 ms for a sensor's next frame. `process` runs on
    every frame as it is read (the GelSight's tracker: it must see every small step) and
    `read()` returns its result. A video file (not paced) is read in order, one frame per
    `read()`; `threaded` overrides which of the two a source gets."""

    def __init__(
        self,
        capture: Any,
        source: str | int,
        live: bool,
        *,
        threaded: bool | None = None,
        process: Callable[[np.ndarray], Any] = lambda frame: frame,
    ) -> None:
        self.capture, self.source = capture, source
        self.threaded = live if threaded is None else threaded
        self.frames_read = 0  # by the thread (or the caller, unthreaded)
        self._process = process
        self._latest: Any = None
        self._error: Exception | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if self.threaded:
            self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
            self._thread.start()

    @classmethod
    def open(cls, source: str | int, settings: CameraSettings | None = None) -> LatestFrame:
        capture, live = open_capture(source, settings)
        require_frames(capture, source, live)
        return cls(capture, source, live)

    def _next(self) -> Any:
        ok, frame = self.capture.read()
        if not ok or frame is None:
            raise CameraError(f"no frame from camera {self.source}")
        self.frames_read += 1
        return self._process(frame)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self._latest = self._next()
            except Exception as exc:  # surfaced by the next read()
                self._error = exc
                return

    def read(self, timeout_s: float = 1.0) -> Any:
        if not self.threaded:
            return self._next()
        deadline = time.monotonic() + timeout_s
        while self._latest is None and self._error is None:
            if time.monotonic() > deadline:
                raise CameraError(f"no frame from camera {self.source} within {timeout_s} s")
            time.sleep(0.002)
        if self._error is not None:
            err = self._error
            raise err if isinstance(err, CameraError) else CameraError(f"{self.source}: {err}")
        return self._latest

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        with contextlib.suppress(Exception):
            self.capture.release()


def require_frames(capture: Any, source: str | int, live: bool) -> None:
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
        settings: CameraSettings | None = None,
    ) -> None:
        self.source = source
        self.crop = settings.crop if settings is not None else 0.0
        capture, live = open_capture(source, settings)
        require_frames(capture, source, live)
        self.tracker = MarkerTracker(rows, cols, dot_diameter_px=dot_diameter_px)
        self._lock = threading.Lock()  # the tracker: tracked in the thread, reset by the caller
        self._frames = LatestFrame(capture, source, live, threaded=threaded, process=self._track)
        self.threaded = self._frames.threaded

    def _track(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The frame (cropped) and its field."""
        if self.crop > 0:  # the gel's edge (its frame and shadow) is no marker
            h, w = frame.shape[:2]
            dy, dx = round(h * self.crop), round(w * self.crop)
            frame = frame[dy : h - dy, dx : w - dx]
        with self._lock:
            try:
                self.tracker.update(frame)
            except TrackerError as exc:
                raise CameraError(f"{self.source}: {exc}") from None
            return frame, self.tracker.field()

    def set_reference(self, frame: np.ndarray | None = None) -> None:
        """Take the undeformed reference: `frame`, or the camera's latest (threaded) or next
        (file) frame."""
        if frame is None:
            frame = self._frames.read()[0]
        with self._lock:
            self.tracker.set_reference(frame)

    def read(self, timeout_s: float = 1.0) -> TactileReading:
        """The field of the latest frame (threaded) or of the next frame (file)."""
        frame, field = self._frames.read(timeout_s)
        return TactileReading(field=field.copy(), frame=frame)

    def close(self) -> None:
        self._frames.close()
