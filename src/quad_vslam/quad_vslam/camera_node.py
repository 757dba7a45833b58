"""camera_node: /camera/image_raw (mono8) + /camera/camera_info from a device, file or folder.

`source` selects the input: a V4L2 device index ("0") or path ("/dev/video0"), a video file,
or a folder of images (played in file-name order at `rate` Hz). Intrinsics come from a
camera_calibration YAML file (the format ROS camera drivers read).
"""
import sys

import numpy as np
from quad_common import node as qnode
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

from . import conversions as conv
from . import params
from .calibration import CalibrationError, CameraCalibration, load_calibration
from .frame_source import open_source, SourceError, to_mono8


class CameraError(Exception):
    """An unusable calibration file or source: camera_node exits 1 with this one line."""


class CameraNode(Node):

    def __init__(self):
        super().__init__('camera_node')
        p = qnode.declare(self, params.CAMERA_NODE)
        qnode.set_priority(self, p['rt_priority'], p['nice'])
        self.source_spec = str(p['source'])
        self.frame_id = str(p['frame_id'])
        self.loop = bool(p['loop'])
        self.retry_period = float(p['retry_period'])
        self.req = (int(p['width']), int(p['height']), float(p['fps']))
        calib_path = str(p['calibration_file'])
        try:
            self.calibration = load_calibration(calib_path) if calib_path else None
        except CalibrationError as e:      # a ValueError, which run() would call a parameter's
            raise CameraError(str(e)) from e
        if self.calibration is None:
            self.get_logger().warning('no calibration_file: publishing an uncalibrated guess '
                                      '(fx = fy = width, principal point at the centre)')
        self.source = open_source(self.source_spec, *self.req)
        rate = float(p['rate'])
        if rate <= 0.0:
            rate = self.source.native_rate() or 30.0
        if self.source.is_device:
            rate = max(rate, 2.0 * self.req[2])   # poll faster than the device delivers
        self.pub_img = self.create_publisher(Image, '/camera/image_raw', qnode.SENSOR_DATA)
        self.pub_info = self.create_publisher(CameraInfo, '/camera/camera_info',
                                              qnode.SENSOR_DATA)
        self._info_cache = {}
        self._warn_once = qnode.WarnOnce(self.get_logger())
        self.published = 0
        self.ended = False
        self.device_lost_since = None
        self.next_retry = 0.0
        if not self.source.is_open:
            self.get_logger().error(f'{self.source.describe()} cannot be opened; retrying '
                                    f'every {self.retry_period:.1f} s')
            self.device_lost_since = self.get_clock().now()
        self.timer = self.create_timer(1.0 / rate, self._tick)
        self.get_logger().info(f'camera_node: {self.source.describe()} at {rate:.1f} Hz, '
                               f'frame_id {self.frame_id}')

    def _info_for(self, w, h):
        key = (w, h)
        if key in self._info_cache:
            return self._info_cache[key]
        info = CameraInfo()
        cal = self.calibration
        if cal is None:
            K = np.array([[w, 0.0, (w - 1) / 2.0], [0.0, w, (h - 1) / 2.0], [0.0, 0.0, 1.0]])
            cal = CameraCalibration(w, h, K, np.zeros(5), 'plumb_bob', np.eye(3),
                                    np.hstack([K, np.zeros((3, 1))]))
        scale = (w / cal.width, h / cal.height)
        if scale != (1.0, 1.0):
            self.get_logger().warning(
                f'image {w}x{h} differs from the calibration {cal.width}x{cal.height}: '
                f'intrinsics scaled by {scale[0]:.3f} x {scale[1]:.3f}')
        conv.calibration_to_camera_info(cal, info, scale)
        info.header.frame_id = self.frame_id
        self._info_cache[key] = info
        return info

    def _tick(self):
        if self.ended:
            return
        now = self.get_clock().now()
        if self.device_lost_since is not None:
            if now.nanoseconds * 1e-9 < self.next_retry:
                return
            self.next_retry = now.nanoseconds * 1e-9 + self.retry_period
            if not self.source.reopen():
                return
            self.get_logger().info(f'{self.source.describe()} is back')
            self.device_lost_since = None
        try:
            frame = self.source.read()
        except SourceError as e:
            self._warn_once(('bad', str(e)[:60]), f'frame skipped: {e}')
            return
        if frame is None:
            if self.source.is_device:
                self.get_logger().error(f'{self.source.describe()}: no frame (device lost?); '
                                        f'retrying every {self.retry_period:.1f} s')
                self.device_lost_since = now
                self.next_retry = now.nanoseconds * 1e-9 + self.retry_period
                self.source.release()
                return
            if self.loop and self.published > 0:
                self.source.rewind()
                frame = self.source.read()
            if frame is None:
                self.get_logger().info(f'end of {self.source.describe()} after '
                                       f'{self.published} frames; stopped publishing')
                self.ended = True
                return
        try:
            img = to_mono8(frame)
        except SourceError as e:
            self._warn_once(('conv', str(e)[:60]), f'frame skipped: {e}')
            return
        h, w = img.shape
        info = self._info_for(w, h)
        stamp = now.to_msg()
        msg = Image()
        msg.header.stamp = stamp
        msg.header.frame_id = self.frame_id
        conv.mono8_to_image(img, msg)
        info.header.stamp = stamp
        try:
            self.pub_info.publish(info)
            self.pub_img.publish(msg)
        except Exception:
            if rclpy.ok():
                raise
            return    # shutting down: the context is gone
        self.published += 1

    def destroy_node(self):
        self.source.release()
        return super().destroy_node()


def main(args=None):
    try:
        return qnode.run('camera_node', CameraNode, args)
    except (CameraError, SourceError) as e:
        print(f'camera_node: {e}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
