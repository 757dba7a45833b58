"""Throughput / loss / latency of bridge_node vs a plain pymavlink receive loop.

Same fake autopilot (a separate process) in both runs: ATTITUDE and RAW_IMU at 200 Hz each,
with a per-stream counter encoded in ATTITUDE.roll and RAW_IMU.xmag and the wall-clock send
time of each recorded, plus vision estimates at 60 Hz the other way.

  baseline: pymavlink udpin loop (recv_match, blocking) in this process; vision sent with
            vision_position_estimate_send on the same connection;
  bridge:   bridge_node (udpin) -> /mavlink/attitude and /imu/mag, received by an rclpy
            subscriber in this process; vision as /vslam/pose at 60 Hz -> the fake.

Loss = share of the messages sent in the measuring window that never arrived; latency =
receive time (wall clock, same machine) - send time. Added latency = bridge - baseline.

    python bench/bench_mavlink.py [--duration 10] [--rate 200] [--vision-rate 60]
Results: out/bench/bench_mavlink.json
"""
import argparse
import json
import math
import os
import pathlib
import subprocess
import sys
import threading
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))

PORT_AP = 14650  # bridge / baseline udpin
VISION_SEQ_STEP = 1e-3  # [m] vision counter encoded in the ENU x position (NED y)


# -- fake autopilot process ---------------------------------------------------------------------
def run_fake(url, seconds, rate, out):
    from quad_mavlink_bridge.fake_autopilot import FakeAutopilot, mav
    fake = FakeAutopilot(url, encode_sequence=True,
                         streams={mav.MAVLINK_MSG_ID_ATTITUDE: rate,
                                  mav.MAVLINK_MSG_ID_RAW_IMU: rate}).start()
    time.sleep(seconds)
    fake.stop()
    vision = [(t, m.y) for t, m in fake.messages('VISION_POSITION_ESTIMATE')]
    with open(out, 'w') as f:
        json.dump({'sent': {k: {str(s): t for s, t in v.items()}
                            for k, v in fake.sent_times.items()},
                   'vision': vision}, f)


def start_fake(seconds, rate, out):
    return subprocess.Popen([sys.executable, __file__, '--fake', f'udpout:127.0.0.1:{PORT_AP}',
                             '--duration', str(seconds), '--rate', str(rate), '--out', out],
                            start_new_session=True)


# -- analysis -------------------------------------------------------------------------------------
def analyse(sent, received, t0, t1):
    """sent {seq: t_send}, received [(seq, t_rx)] -> loss, latency stats (window [t0, t1])."""
    first = {}
    for seq, t in received:
        first.setdefault(seq, t)
    window = {int(s): t for s, t in sent.items() if t0 <= t <= t1}
    lat = np.array([first[s] - t for s, t in window.items() if s in first]) * 1e3
    n = len(window)
    lost = n - lat.size
    return {
        'sent': n, 'lost': lost, 'loss_pct': 100.0 * lost / max(1, n),
        'lat_p50_ms': float(np.percentile(lat, 50)) if lat.size else math.nan,
        'lat_p95_ms': float(np.percentile(lat, 95)) if lat.size else math.nan,
        'lat_p99_ms': float(np.percentile(lat, 99)) if lat.size else math.nan,
        'lat_mean_ms': float(lat.mean()) if lat.size else math.nan,
    }


def cpu_seconds(pid):
    try:
        fields = pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError):
        return math.nan


def vision_sender(send, rate, seconds, log):
    period = 1.0 / rate
    t_next = time.time()
    seq = 0
    end = time.time() + seconds
    while time.time() < end:
        now = time.time()
        if now < t_next:
            time.sleep(t_next - now)
        send(seq)
        log[seq] = time.time()
        seq += 1
        t_next += period


# -- baseline ---------------------------------------------------------------------------------
def run_baseline(args, tmp):
    from quad_mavlink_bridge.fake_autopilot import ROLL_SEQ_STEP
    from pymavlink import mavutil
    conn = mavutil.mavlink_connection(f'udpin:127.0.0.1:{PORT_AP}', dialect='ardupilotmega')
    out = str(tmp / 'fake_baseline.json')
    total = args.warmup + args.duration + 1.0
    fake = start_fake(total, args.rate, out)
    rx = {'ATTITUDE': [], 'RAW_IMU': []}
    stop = threading.Event()

    def loop():
        while not stop.is_set():
            m = conn.recv_match(blocking=True, timeout=0.1)
            if m is None:
                continue
            t = time.time()
            mt = m.get_type()
            if mt == 'ATTITUDE':
                rx[mt].append((int(round((m.roll + 1.5) / ROLL_SEQ_STEP)), t))
            elif mt == 'RAW_IMU':
                rx[mt].append((int(m.xmag), t))

    th = threading.Thread(target=loop, daemon=True)
    th.start()
    time.sleep(args.warmup)
    t0 = time.time()
    vlog = {}
    lock = threading.Lock()

    def send(seq):
        with lock:
            conn.mav.vision_position_estimate_send(int(time.time() * 1e6), 0.0,
                                                   seq * VISION_SEQ_STEP, 0.0, 0.0, 0.0, 0.0)

    vision_sender(send, args.vision_rate, args.duration, vlog)
    t1 = time.time()
    fake.wait(30)
    stop.set()
    th.join(2)
    conn.close()
    return collect_results(out, rx, vlog, t0, t1, cpu=math.nan)


def collect_results(fake_out, rx, vlog, t0, t1, cpu):
    with open(fake_out) as f:
        data = json.load(f)
    res = {}
    for mt in ('ATTITUDE', 'RAW_IMU'):
        res[mt] = analyse(data['sent'][mt], rx[mt], t0, t1 - 0.2)
    vis_rx = [(int(round(y / VISION_SEQ_STEP)), t) for t, y in data['vision']]
    res['VISION'] = analyse({str(k): v for k, v in vlog.items()}, vis_rx, t0, t1 - 0.2)
    res['cpu_pct'] = cpu
    return res


# -- bridge -----------------------------------------------------------------------------------
def run_bridge(args, tmp):
    from geometry_msgs.msg import PoseStamped
    from harness import RosGraph
    from quad_interfaces.msg import LinkStatus
    from quad_mavlink_bridge import conversions as cv
    from quad_mavlink_bridge.fake_autopilot import ROLL_SEQ_STEP
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, MagneticField
    # Best effort like the publisher (sensor data QoS), with a deeper local queue than
    # qos_profile_sensor_data's 5, so a stall of this measuring process on the loaded machine
    # is not counted as loss of the bridge.
    sub_qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)

    rx = {'ATTITUDE': [], 'RAW_IMU': []}

    def on_att(m):
        t = time.time()
        o = m.orientation
        roll = cv.enu_flu_to_attitude_euler((o.x, o.y, o.z, o.w))[0]
        rx['ATTITUDE'].append((int(round((roll + 1.5) / ROLL_SEQ_STEP)), t))

    def on_mag(m):
        t = time.time()
        rx['RAW_IMU'].append((int(round(m.magnetic_field.x / cv.MGAUSS_TO_TESLA)), t))

    with RosGraph(tmp / 'graph') as g:
        g.node.create_subscription(Imu, '/mavlink/attitude', on_att, sub_qos)
        g.node.create_subscription(MagneticField, '/imu/mag', on_mag, sub_qos)
        status = g.collect('/mavlink/status', LinkStatus)
        pub = g.publisher('/vslam/pose', PoseStamped)
        bridge = g.start('quad_mavlink_bridge', 'bridge_node', params={
            'connection_url': f'udpin:127.0.0.1:{PORT_AP}', 'rate_attitude': args.rate,
            'rate_imu': args.rate, 'rate_scaled_pressure': 0.0, 'rate_rc_channels': 0.0,
            'rate_servo_output_raw': 0.0})
        assert g.wait_for_topic('/mavlink/status', 15)
        out = str(tmp / 'fake_bridge.json')
        total = args.warmup + args.duration + 1.0
        fake = start_fake(total, args.rate, out)
        assert g.wait_for_subscriber(pub, timeout=10)
        time.sleep(args.warmup)
        t0 = time.time()
        c0 = cpu_seconds(bridge.pid)
        vlog = {}

        def send(seq):
            msg = PoseStamped()
            msg.header.stamp = g.node.get_clock().now().to_msg()
            msg.header.frame_id = 'map'
            msg.pose.position.x = seq * VISION_SEQ_STEP  # ENU x = NED y
            msg.pose.orientation.w = 1.0
            pub.publish(msg)

        vision_sender(send, args.vision_rate, args.duration, vlog)
        t1 = time.time()
        cpu = 100.0 * (cpu_seconds(bridge.pid) - c0) / (t1 - t0)
        fake.wait(30)
        time.sleep(0.3)
        g.stop(bridge)
        st = status.msgs[-1]
    res = collect_results(out, rx, vlog, t0, t1, cpu)
    # MAVLink-side accounting of the bridge (sequence gaps seen by the bridge itself).
    res['link'] = {'packets_received': st.packets_received, 'packets_lost': st.packets_lost,
                   'packets_undecodable': st.packets_undecodable}
    return res


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=10.0, help='measuring time [s]')
    ap.add_argument('--warmup', type=float, default=2.5, help='[s]')
    ap.add_argument('--rate', type=float, default=200.0, help='ATTITUDE and RAW_IMU [Hz]')
    ap.add_argument('--vision-rate', type=float, default=60.0, help='[Hz]')
    ap.add_argument('--fake', default=None, help=argparse.SUPPRESS)
    ap.add_argument('--out', default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    sys.setswitchinterval(0.0005)  # same for the receivers of both runs and the fake
    if args.fake:
        run_fake(args.fake, args.duration, args.rate, args.out)
        return
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    out_dir = ROOT / 'out' / 'bench'
    tmp = out_dir / 'mavlink_tmp'
    tmp.mkdir(parents=True, exist_ok=True)
    base = run_baseline(args, tmp)
    bridge = run_bridge(args, tmp)
    print(f'\nATTITUDE + RAW_IMU at {args.rate:.0f} Hz each, vision out at '
          f'{args.vision_rate:.0f} Hz, {args.duration:.0f} s\n')
    hdr = (f'{"stream":10s} {"":9s} {"sent":>6s} {"loss %":>7s} {"p50 ms":>7s} '
           f'{"p95 ms":>7s} {"p99 ms":>7s}')
    print(hdr)
    print('-' * len(hdr))
    for k in ('ATTITUDE', 'RAW_IMU', 'VISION'):
        for name, r in (('pymavlink', base[k]), ('bridge', bridge[k])):
            print(f'{k:10s} {name:9s} {r["sent"]:6d} {r["loss_pct"]:7.2f} '
                  f'{r["lat_p50_ms"]:7.2f} {r["lat_p95_ms"]:7.2f} {r["lat_p99_ms"]:7.2f}')
        b, r = base[k], bridge[k]
        added = r['lat_p50_ms'] - b['lat_p50_ms']
        ratio = r['lat_p50_ms'] / b['lat_p50_ms'] if b['lat_p50_ms'] > 0 else math.nan
        print(f'{"":10s} {"ratio":9s} {"":6s} {"":7s} {ratio:7.2f}x  added p50 {added:.2f} ms, '
              f'p95 {r["lat_p95_ms"] - b["lat_p95_ms"]:.2f} ms')
    print(f'\nbridge_node CPU: {bridge["cpu_pct"]:.1f} % of one core; its LinkStatus: '
          f'{bridge["link"]["packets_received"]} received, {bridge["link"]["packets_lost"]} '
          f'lost on the MAVLink side (the rest of the loss is on the DDS best-effort hop)')
    ok = all(bridge[k]['loss_pct'] <= 1.0 for k in ('ATTITUDE', 'RAW_IMU', 'VISION')) and all(
        bridge[k]['lat_p50_ms'] - base[k]['lat_p50_ms'] <= 5.0
        for k in ('ATTITUDE', 'RAW_IMU', 'VISION'))
    print(f'target (loss <= 1 %, added p50 latency <= 5 ms): {"MET" if ok else "NOT MET"}')
    result = {'args': vars(args), 'baseline_pymavlink': base, 'bridge': bridge, 'target_met': ok}
    (out_dir / 'bench_mavlink.json').write_text(json.dumps(result, indent=2))
    print(f'written {out_dir / "bench_mavlink.json"}')


if __name__ == '__main__':
    main()
