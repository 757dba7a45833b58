"""arm: put the autopilot behind a running bridge_node in its flight mode and arm it.

    ros2 run quad_mavlink_bridge arm [--node /bridge_node] [--timeout 60] [--disarm]

Calls the bridge's ~/set_mode (the mode of its `mode` parameter) and then ~/arm, again and
again until the autopilot accepts (ArduPilot refuses to arm for a while after boot, e.g.
"Gyros inconsistent"), or until --timeout seconds have passed: exit code 0 when armed, 1
otherwise. Arming stays explicit: nothing arms unless this (or a service call) asks.
"""
import argparse
import sys
import time

import rclpy
from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger


def _call(node, client, request, timeout):
    if not client.wait_for_service(timeout_sec=min(timeout, 2.0)):
        return False, f'{client.srv_name} not available'
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    if not future.done() or future.result() is None:
        return False, f'{client.srv_name}: no answer'
    return future.result().success, future.result().message


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--node', default='/bridge_node', help='the bridge (default %(default)s)')
    ap.add_argument('--timeout', type=float, default=60.0, help='give up after [s]')
    ap.add_argument('--retry', type=float, default=1.0, help='pause between attempts [s]')
    ap.add_argument('--disarm', action='store_true', help='disarm instead')
    args, ros_args = ap.parse_known_args(argv)
    rclpy.init(args=ros_args)
    node = Node('arm')
    mode = node.create_client(Trigger, f'{args.node}/set_mode')
    arm = node.create_client(SetBool, f'{args.node}/arm')
    deadline = time.monotonic() + args.timeout
    done, last = False, ''
    try:
        while not done and time.monotonic() < deadline:
            if not args.disarm:
                ok, last = _call(node, mode, Trigger.Request(), 5.0)
            else:
                ok = True
            if ok:
                ok, last = _call(node, arm, SetBool.Request(data=not args.disarm), 5.0)
            done = ok
            if not done:
                print(f'arm: not yet ({last}); retrying', flush=True)
                time.sleep(args.retry)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(f'arm: {"disarmed" if args.disarm else "armed"}' if done else
          f'arm: gave up after {args.timeout} s ({last})', flush=True)
    return 0 if done else 1


if __name__ == '__main__':
    sys.exit(main())
