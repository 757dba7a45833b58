"""quad_vslam.compression: JPEG encode/decode of Image fields, image_transport format."""
import array

import numpy as np
import pytest
from quad_vslam import compression as cz


def _scene(h=48, w=64):
    """A smooth test image (JPEG keeps it within a few grey levels)."""
    y, x = np.mgrid[0:h, 0:w]
    return (128 + 60 * np.sin(x / 7.0) * np.cos(y / 9.0)).astype(np.uint8)


def test_mono8_round_trip_within_jpeg_tolerance():
    img = _scene()
    arr = cz.image_array(48, 64, 'mono8', 64, array.array('B', img.tobytes()))
    assert np.array_equal(arr, img)
    fmt, data = cz.encode_jpeg(arr, 'mono8', 90)
    assert fmt == 'mono8; jpeg compressed mono8'
    assert data[:2] == b'\xff\xd8'                      # JPEG SOI marker
    back = cz.decode_jpeg(fmt, data)
    assert back.shape == img.shape
    assert np.abs(back.astype(int) - img).mean() < 2.0


def test_bgr8_and_rgb8_keep_channel_order():
    img = np.zeros((32, 40, 3), np.uint8)
    img[..., 0] = 200                                   # blue in bgr8
    fmt, data = cz.encode_jpeg(cz.image_array(32, 40, 'bgr8', 120, img.tobytes()), 'bgr8', 95)
    assert fmt == 'bgr8; jpeg compressed bgr8'
    back = cz.decode_jpeg(fmt, data)
    assert back.shape == (32, 40, 3)
    assert abs(int(back[..., 0].mean()) - 200) < 4 and back[..., 2].mean() < 4
    fmt, data = cz.encode_jpeg(img, 'rgb8', 95)        # the same bytes read as rgb8: red
    assert fmt == 'rgb8; jpeg compressed bgr8'
    back = cz.decode_jpeg(fmt, data)
    assert abs(int(back[..., 2].mean()) - 200) < 4 and back[..., 0].mean() < 4


def test_row_padding_is_removed():
    img = _scene(10, 30)
    padded = np.zeros((10, 32), np.uint8)
    padded[:, :30] = img
    assert np.array_equal(cz.image_array(10, 30, 'mono8', 32, padded.tobytes()), img)


def test_quality_changes_size():
    img = np.random.default_rng(1).integers(0, 255, (64, 64), dtype=np.uint8)
    small = len(cz.encode_jpeg(img, 'mono8', 10)[1])
    large = len(cz.encode_jpeg(img, 'mono8', 95)[1])
    assert small < large


@pytest.mark.parametrize('h, w, enc, step, n', [
    (4, 4, 'mono16', 8, 32),        # unsupported encoding
    (4, 4, 'mono8', 4, 15),         # data too short
    (4, 4, 'mono8', 4, 17),         # data too long
    (4, 4, 'bgr8', 4, 16),          # step below width x 3
    (0, 4, 'mono8', 4, 0),          # empty
])
def test_bad_images_raise(h, w, enc, step, n):
    with pytest.raises(cz.ImageError):
        cz.image_array(h, w, enc, step, bytes(n))


def test_decode_rejects_garbage():
    with pytest.raises(cz.ImageError):
        cz.decode_jpeg('mono8; jpeg compressed mono8', b'not a jpeg')
