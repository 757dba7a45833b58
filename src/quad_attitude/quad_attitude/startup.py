"""Node plumbing shared by dcm_node and controller_node: parameter descriptors, and one-line
start-up errors for bad parameters and malformed parameter files.

rclpy raises on an out-of-range or wrongly typed parameter when it is declared, and rcl
fails rclpy.init() on a parameter file it cannot parse; the nodes print the line returned by
``error_text`` (naming the parameter and the allowed range, or the file) and exit non-zero.
"""
import re
import sys

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException

# Exceptions that mean "the configuration is wrong" while a node is being built.
CONFIG_ERRORS = (ParameterException, ValueError, TypeError, RCLError)
EXIT_CODE = 2
GAP_LOG_PERIOD = 5.0    # stamp seconds between two IMU gap warnings at most


def describe(text, lo=None, hi=None):
    """ParameterDescriptor with a description and, if given, a float range [lo, hi]."""
    d = ParameterDescriptor(description=text)
    if lo is not None:
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    return d


def error_text(exc):
    """A single line describing a configuration error."""
    text = ' '.join(str(exc).split())
    if isinstance(exc, ParameterException):
        if 'Reason: ' in text:     # InvalidParameterValueException: '... Reason: R: name'
            text = text.split('Reason: ', 1)[1].rsplit(': ', 1)[0]
        return f'bad parameter: {text}; not started'
    if isinstance(exc, RCLError):
        text = re.sub(r',? at \S+:\d+', '', text)      # rcl's source locations
        return f'cannot start: {text}'
    return f'configuration error: {text}; not started'


def run(name, node_class, args=None):
    """main() of a node: clean start-up errors, spin, exit code 0 on SIGINT/SIGTERM."""
    try:
        rclpy.init(args=args)
    except CONFIG_ERRORS as exc:    # malformed --ros-args or parameter file
        print(f'{name}: {error_text(exc)}', file=sys.stderr)
        return EXIT_CODE
    node = None
    code = 0
    try:
        try:
            node = node_class()
        except CONFIG_ERRORS as exc:    # out-of-range / wrongly typed parameter
            print(f'{name}: {error_text(exc)}', file=sys.stderr)
            code = EXIT_CODE
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if rclpy.ok():
            raise
        # SIGINT/SIGTERM shut the context down while spin() was building its wait set
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
