"""dcm_node: /imu/data_raw + /imu/mag -> /imu/data (DCM attitude, REP-145).

Converts messages and calls quad_attitude.estimator.DcmEstimator, which owns the estimate's
life cycle (input checks, start-up averaging, resets on a backward stamp, gaps, the
magnetometer sample chosen by stamp). Every /imu/data_raw sample it answers gives one
/imu/data message with the same header. Parameters: quad_attitude.parameters.DCM_NODE.
"""
import sys

from quad_common.events import log
from quad_common.node import declare, reliable, run, SENSOR_DATA, sensor_data, stamp_to_s
from quad_common.node import WarnOnce
from rclpy.node import Node
from sensor_msgs.msg import Imu, MagneticField

from . import conversions as cv
from .estimator import DcmEstimator
from .parameters import dcm_config, DCM_NODE, orientation_covariance


class DcmNode(Node):

    def __init__(self):
        super().__init__('dcm_node')
        values = declare(self, DCM_NODE)
        self.core = DcmEstimator(dcm_config(values))
        self.cov = orientation_covariance(values)
        self.warn_once = WarnOnce(self.get_logger())
        # Best effort like every sensor stream, but with room for 0.5 s of samples: the filter
        # integrates every sample, so a callback delayed by a busy CPU must not lose any.
        # `reliable: true` (replays, tests in lockstep) makes the three topics reliable.
        rel = values['reliable']
        self.pub = self.create_publisher(Imu, '/imu/data',
                                         reliable(100) if rel else SENSOR_DATA)
        qos = reliable(100) if rel else sensor_data(100)
        # The magnetometer first: when both are ready in one executor wait, the executor takes
        # them in the order they were made, so a field sample stamped before an IMU sample is
        # in the history when that sample is estimated (results then depend on stamps only).
        self.create_subscription(MagneticField, '/imu/mag', self.on_mag, qos)
        self.create_subscription(Imu, '/imu/data_raw', self.on_imu, qos)

    def log(self):
        log(self.core.take_events(), self.get_logger(), self.warn_once)

    def on_mag(self, msg: MagneticField):
        self.core.on_mag(stamp_to_s(msg.header.stamp), cv.vec3(msg.magnetic_field))
        self.log()

    def on_imu(self, msg: Imu):
        state = self.core.on_imu(stamp_to_s(msg.header.stamp), cv.vec3(msg.angular_velocity),
                                 cv.vec3(msg.linear_acceleration), cv.gyro_known(msg))
        self.log()
        if state is not None:
            self.pub.publish(cv.imu_estimate_msg(msg, state, self.cov))


def main(args=None):
    return run('dcm_node', DcmNode, args)


if __name__ == '__main__':
    sys.exit(main())
