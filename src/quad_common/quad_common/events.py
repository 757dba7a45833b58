"""What the pure cores have to say (pure Python): log events and the IMU-gap throttle.

The cores (quad_attitude's Supervisor and DcmEstimator, quad_vslam's VslamEstimator) do not
log: they return `Event`s, which their node writes to the ROS log with `log` (an event with a
`once` key only the first time that key comes up).
"""
from typing import NamedTuple, Optional

GAP_LOG_PERIOD = 5.0    # stamp seconds between two IMU gap warnings at most


class Event(NamedTuple):
    level: str                  # 'info', 'warning' or 'error'
    text: str
    once: Optional[str] = None  # key: logged the first time it comes up only


class GapLog:
    """Whether a gap in a sample stream is worth a log line: a gap is an episode, so one line
    each, at most one per GAP_LOG_PERIOD of stamps unless twice as long as the last logged."""

    def __init__(self):
        self.last = None        # (stamp, gap) of the last gap logged [s]

    def due(self, t, gap):
        if (self.last is None or t - self.last[0] >= GAP_LOG_PERIOD
                or gap > 2.0 * self.last[1]):
            self.last = (t, gap)
            return True
        return False


def log(events, logger, warn_once):
    """Write events to a node's logger (`warn_once`: a quad_common.node.WarnOnce of it).

    One call per severity on its own line: rclpy refuses one call site with two severities."""
    for e in events:
        if e.once is not None:
            warn_once(e.once, e.text)
        elif e.level == 'info':
            logger.info(e.text)
        elif e.level == 'warning':
            logger.warning(e.text)
        else:
            logger.error(e.text)
