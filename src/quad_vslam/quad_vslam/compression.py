"""JPEG encode/decode of sensor_msgs images (pure: numpy + OpenCV, no ROS).

The CompressedImage.format strings follow image_transport's `compressed` plugin: the raw
encoding, "; jpeg compressed ", then the encoding of the JPEG's pixels ("mono8" for grey
images, "bgr8" for colour), e.g. "mono8; jpeg compressed mono8".
"""
import cv2
import numpy as np
from quad_common.params import Param

# encoding → (channels, JPEG pixel encoding, conversion to what cv2.imencode wants)
ENCODINGS = {
    'mono8': (1, 'mono8', None),
    '8uc1': (1, 'mono8', None),
    'bgr8': (3, 'bgr8', None),
    'rgb8': (3, 'bgr8', cv2.COLOR_RGB2BGR),
}


class ImageError(ValueError):
    """An image that cannot be compressed (encoding, sizes or data length wrong)."""


def image_array(height, width, encoding, step, data):
    """The H×W (mono) or H×W×3 uint8 array of an image's fields; ImageError if inconsistent."""
    enc = encoding.lower()
    if enc not in ENCODINGS:
        raise ImageError(f'unsupported encoding {encoding!r} (mono8, bgr8, rgb8)')
    ch = ENCODINGS[enc][0]
    if height <= 0 or width <= 0:
        raise ImageError(f'empty image {width}x{height}')
    if step < width * ch:
        raise ImageError(f'step {step} < width {width} x {ch} channel(s)')
    try:
        buf = np.frombuffer(data, dtype=np.uint8)     # bytes, array.array (rclpy), memoryview
    except TypeError:
        buf = np.asarray(data, dtype=np.uint8).ravel()
    if buf.size != step * height:
        raise ImageError(f'{buf.size} bytes of data, {step} x {height} expected '
                         f'({width}x{height} {encoding})')
    rows = buf.reshape(height, step)[:, :width * ch]
    return rows.reshape(height, width) if ch == 1 else rows.reshape(height, width, 3)


def jpeg_format(encoding):
    """image_transport's CompressedImage.format for a JPEG of an image of `encoding`."""
    return f'{encoding}; jpeg compressed {ENCODINGS[encoding.lower()][1]}'


def encode_jpeg(img, encoding, quality):
    """(format, JPEG bytes) of an array of `encoding` at `quality` (1…100)."""
    conv = ENCODINGS[encoding.lower()][2]
    src = cv2.cvtColor(img, conv) if conv is not None else img
    ok, buf = cv2.imencode('.jpg', np.ascontiguousarray(src),
                           [int(cv2.IMWRITE_JPEG_QUALITY), int(quality)])
    if not ok:
        raise ImageError('JPEG encoding failed')
    return jpeg_format(encoding), buf.tobytes()


def decode_jpeg(fmt, data):
    """Array of a CompressedImage: H×W for '... compressed mono8', H×W×3 BGR otherwise."""
    grey = fmt.strip().endswith('mono8')
    img = cv2.imdecode(np.frombuffer(bytes(data), dtype=np.uint8),
                       cv2.IMREAD_GRAYSCALE if grey else cv2.IMREAD_COLOR)
    if img is None:
        raise ImageError('not a decodable JPEG')
    return img


# image_compress's parameters
IMAGE_COMPRESS = (
    Param('topic', '/camera/image_raw', 'sensor_msgs/Image input; the output is '
          '<topic>/compressed'),
    Param('jpeg_quality', 80, 'JPEG quality', '', (1, 100)),
)
