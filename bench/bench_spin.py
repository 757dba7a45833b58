"""CPU per message of the spin loops a node can run on (issue 17): quad_common.node.spin_node,
rclpy's SingleThreadedExecutor (rclpy.spin) and rclpy's C++ EventsExecutor, side by side.

Two processes ping-pong a sensor_msgs/Imu (reliable) in lockstep, as the lockstep graph does:
`ping` publishes message k+1 when message k came back from `pong`. Both spin with the loop
under test. Printed per loop: round trips per second and the ping process's CPU per round trip
(one take, one callback, one publish). The loops run interleaved, `--rounds` times each.

    source scripts/env.sh
    python bench/bench_spin.py --netns [--seconds 5] [--rounds 2]

Every process it starts it stops by PID.
"""
import argparse
import os
import random
import subprocess
import sys
import time

LOOPS = ('rclpy', 'spin_node', 'events')


def child(role, loop, seconds):
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu
    rclpy.init()
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    node = Node(role)
    out, back = ('ping', 'pong') if role == 'ping' else ('pong', 'ping')
    pub = node.create_publisher(Imu, out, qos)
    state = {'n': 0, 't0': None}

    def on_msg(msg):
        if role == 'pong':
            pub.publish(msg)
            return
        state['n'] += 1
        if time.monotonic() - state['t0'] > seconds:
            cpu = time.process_time() - state['c0']
            wall = time.monotonic() - state['t0']
            print(f'{loop} {state["n"] / wall:.0f} {1e6 * cpu / state["n"]:.1f}', flush=True)
            rclpy.shutdown()
            return
        msg.header.stamp.sec = state['n']
        pub.publish(msg)

    def kick():
        if state['t0'] is None and pub.get_subscription_count():
            state['t0'], state['c0'] = time.monotonic(), time.process_time()
            pub.publish(Imu())
    node.create_subscription(Imu, back, on_msg, qos)
    if role == 'ping':
        node.create_timer(0.5, kick)
    try:
        if loop == 'rclpy':
            rclpy.spin(node)
        elif loop == 'spin_node':
            from quad_common.node import spin_node
            spin_node(node)
        else:
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor()
            executor.add_node(node)
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:   # pong: stopped by SIGINT
        pass
    except Exception:       # noqa: B902  (the context shut down under the spin)
        if rclpy.ok():
            raise


def one(loop, seconds, env):
    cmd = [sys.executable, __file__, '--child']
    pong = subprocess.Popen(cmd + ['pong', loop, '0'], env=env)
    try:
        out = subprocess.run(cmd + ['ping', loop, str(seconds)], env=env, capture_output=True,
                             text=True, timeout=seconds + 60)
    finally:
        pong.send_signal(subprocess.signal.SIGINT)
        try:
            pong.wait(10)
        except subprocess.TimeoutExpired:
            pong.kill()
            pong.wait()
    _, rate, cpu = out.stdout.split()
    return float(rate), float(cpu)


def main():
    if len(sys.argv) > 1 and sys.argv[1] == '--child':
        return child(sys.argv[2], sys.argv[3], float(sys.argv[4]))
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=5.0)
    ap.add_argument('--rounds', type=int, default=2)
    ap.add_argument('--netns', action='store_true', help='re-run inside unshare -n (root)')
    args = ap.parse_args()
    if args.netns and not os.environ.get('QUAD_IN_NETNS'):
        argv = [a for a in sys.argv if a != '--netns']
        return subprocess.call(['unshare', '-n', 'env', 'QUAD_IN_NETNS=1', 'bash', '-c',
                                'ip link set lo up && exec "$0" "$@"', sys.executable] + argv)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', str(random.randint(100, 119))))
    results = {loop: [] for loop in LOOPS}
    for _ in range(args.rounds):
        for loop in LOOPS:
            results[loop].append(one(loop, args.seconds, env))
    base = min(c for _, c in results['rclpy'])
    print(f'{"loop":10s} {"round trips/s":>14s} {"CPU us per round trip (best)":>30s} '
          f'{"÷ rclpy":>8s}')
    for loop, rs in results.items():
        cpu = min(c for _, c in rs)
        print(f'{loop:10s} {max(r for r, _ in rs):14.0f} {cpu:30.1f} {cpu / base:8.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
