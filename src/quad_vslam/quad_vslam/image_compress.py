"""image_compress: sensor_msgs/Image → sensor_msgs/CompressedImage (JPEG) on <topic>/compressed.

The image_transport naming and format string ("mono8; jpeg compressed mono8"), without
image_transport (not on PyPI): `topic` selects the input (/camera/image_raw by default,
/vslam/debug_image for the annotated V-SLAM view), the header is copied unchanged, and
both topics use the sensor-data QoS of the other image topics. mono8, bgr8 and rgb8 inputs;
an unusable image is dropped with one warning per kind, the node keeps running.
"""
import array
import sys

from quad_common import node as qnode
from rclpy.node import Node
from sensor_msgs.msg import CompressedImage, Image

from . import compression


class ImageCompress(Node):

    def __init__(self):
        super().__init__('image_compress')
        p = qnode.declare(self, compression.IMAGE_COMPRESS)
        topic = str(p['topic']).rstrip('/')
        if not topic:
            raise ValueError('topic must not be empty')
        self.quality = int(p['jpeg_quality'])
        self._warn_once = qnode.WarnOnce(self.get_logger())
        self.published = 0
        self.dropped = 0
        out = topic + '/compressed'
        self.pub = self.create_publisher(CompressedImage, out, qnode.SENSOR_DATA)
        self.sub = self.create_subscription(Image, topic, self._on_image, qnode.SENSOR_DATA)
        self.get_logger().info(f'{topic} → {out} (JPEG quality {self.quality})')

    def _on_image(self, msg):
        try:
            img = compression.image_array(msg.height, msg.width, msg.encoding, msg.step,
                                          msg.data)
            fmt, data = compression.encode_jpeg(img, msg.encoding, self.quality)
        except compression.ImageError as e:
            self.dropped += 1
            self._warn_once(str(e).split(' ', 1)[0] + msg.encoding, f'image dropped: {e}')
            return
        out = CompressedImage()
        out.header = msg.header
        out.format = fmt
        out.data = array.array('B', data)
        self.pub.publish(out)
        self.published += 1

    def destroy_node(self):
        self.get_logger().info(f'{self.published} images compressed, {self.dropped} dropped')
        return super().destroy_node()


def main(args=None):
    return qnode.run('image_compress', ImageCompress, args)


if __name__ == '__main__':
    sys.exit(main())
