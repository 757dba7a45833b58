"""Frame sources for camera_node: V4L2 device, video file, image folder (no ROS here)."""
import os
import re

import cv2
import numpy as np

IMAGE_EXTENSIONS = ('.png', '.pgm', '.ppm', '.jpg', '.jpeg', '.bmp', '.tif', '.tiff')


class SourceError(RuntimeError):
    pass


def to_mono8(frame):
    """Any 8/16-bit grey or BGR(A) frame → mono8."""
    if frame is None or not isinstance(frame, np.ndarray) or frame.size == 0:
        raise SourceError('empty frame')
    if frame.dtype == np.uint16:
        frame = (frame >> 8).astype(np.uint8)
    elif frame.dtype != np.uint8:
        raise SourceError(f'unsupported pixel type {frame.dtype}')
    if frame.ndim == 2:
        return frame
    if frame.ndim == 3 and frame.shape[2] == 1:
        return frame[:, :, 0]
    if frame.ndim == 3 and frame.shape[2] == 3:
        return cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    if frame.ndim == 3 and frame.shape[2] == 4:
        return cv2.cvtColor(frame, cv2.COLOR_BGRA2GRAY)
    raise SourceError(f'unsupported frame shape {frame.shape}')


class FolderSource:
    is_device = False

    def __init__(self, path):
        self.path = path
        self.files = sorted(os.path.join(path, f) for f in os.listdir(path)
                            if f.lower().endswith(IMAGE_EXTENSIONS))
        if not self.files:
            raise SourceError(f'no images ({", ".join(IMAGE_EXTENSIONS)}) in folder {path}')
        self.index = 0

    def describe(self):
        return f'folder {self.path} ({len(self.files)} images)'

    def native_rate(self):
        return None

    def read(self):
        if self.index >= len(self.files):
            return None
        fn = self.files[self.index]
        self.index += 1
        img = cv2.imread(fn, cv2.IMREAD_UNCHANGED)
        if img is None:
            raise SourceError(f'cannot decode image {fn}')
        return img

    def rewind(self):
        self.index = 0

    is_open = True

    def release(self):
        pass

    def reopen(self):
        return True


class CaptureSource:
    """cv2.VideoCapture on a device (index or path) or a video file."""

    def __init__(self, spec, width, height, fps, is_device):
        self.spec = spec
        self.is_device = is_device
        self.req = (width, height, fps)
        self.cap = None
        # a device that is not there (yet) is retried by the caller; a file must open
        if not self.reopen() and not is_device:
            raise SourceError(f'cannot open video file {spec}')

    def describe(self):
        return f'{"device" if self.is_device else "video file"} {self.spec}'

    def native_rate(self):
        fps = self.cap.get(cv2.CAP_PROP_FPS) if self.cap is not None else 0.0
        return fps if fps and np.isfinite(fps) and fps > 0 else None

    def reopen(self):
        self.release()
        target = self.spec
        m = re.fullmatch(r'/dev/video(\d+)', self.spec)
        if self.spec.isdigit() or m:
            target = int(m.group(1) if m else self.spec)
        cap = cv2.VideoCapture(target, cv2.CAP_V4L2) if isinstance(target, int) else \
            cv2.VideoCapture(target)
        if not cap.isOpened():
            cap.release()
            return False
        if self.is_device:
            w, h, fps = self.req
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, w)
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, h)
            cap.set(cv2.CAP_PROP_FPS, fps)
        self.cap = cap
        return True

    @property
    def is_open(self):
        return self.cap is not None

    def read(self):
        if self.cap is None:
            return None
        ok, frame = self.cap.read()
        return frame if ok else None

    def rewind(self):
        if self.is_device:
            return
        self.cap.set(cv2.CAP_PROP_POS_FRAMES, 0)

    def release(self):
        if self.cap is not None:
            self.cap.release()
            self.cap = None


def open_source(spec, width=640, height=480, fps=30.0):
    spec = str(spec).strip()
    if not spec:
        raise SourceError('empty source')
    if os.path.isdir(spec):
        return FolderSource(spec)
    if spec.isdigit() or spec.startswith('/dev/'):
        return CaptureSource(spec, width, height, fps, True)
    if os.path.isfile(spec):
        return CaptureSource(spec, width, height, fps, False)
    raise SourceError(f'source {spec!r} is neither a device, a video file nor a folder')
