"""Throughput of bag_recorder: publishers blast small messages (sensor_msgs/Imu) at rising rates.

    PYTHONPATH=. python bench/bench_recorder.py [--rates 5000,10000,20000] [--seconds 3]
        [--publishers 2] [--reliability reliable|best_effort]

For each rate a fresh recorder (a subprocess, default parameters) records one topic fed by
``--publishers`` publisher processes, each publishing a pre-built message in a paced tight loop
for ``--seconds``. Each message carries its publisher index (stamp.sec) and sequence number
(stamp.nanosec), so the bag shows exactly which messages were lost. Printed per rate: what the
publishers achieved, what was recorded (count, lost, msg/s and MB/s of message bytes over the
recorded span) and the file size. DDS runs on its own domain, localhost only, over UDPv4 on
127.0.0.1 (sealab_ros.graph.localhost_only_env).
"""
import argparse
import json
import os
import signal
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOPIC = '/bench/imu'
MATCH_TIMEOUT = 20.0
EXIT_TIMEOUT = 30.0


def _env(domain):
    from sealab_ros.graph import localhost_only_env
    env = localhost_only_env(os.environ)   # UDP on 127.0.0.1, no shared memory
    env.update({'ROS_DOMAIN_ID': str(domain), 'PYTHONUNBUFFERED': '1',
                'PYTHONPATH': os.pathsep.join(filter(None, [str(ROOT),
                                                            env.get('PYTHONPATH')]))})
    return env


def publisher_main(index, rate, seconds, start_at, reliability, depth):
    """One publisher process: wait for the recorder, then publish ``rate`` msg/s from start_at."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu
    rclpy.init()
    node = rclpy.create_node(f'bench_publisher_{index}')
    qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE
                     if reliability == 'reliable' else ReliabilityPolicy.BEST_EFFORT)
    publisher = node.create_publisher(Imu, TOPIC, qos)
    deadline = time.monotonic() + MATCH_TIMEOUT
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.02)
    matched = publisher.get_subscription_count() > 0
    msg = Imu()
    msg.header.frame_id = 'imu_link'
    msg.header.stamp.sec = index
    msg.linear_acceleration.z = 9.81
    stamp = msg.header.stamp
    publish = publisher.publish
    while time.time() < start_at:
        time.sleep(0.001)
    total = int(rate * seconds)
    t0 = time.perf_counter()
    sent = 0
    while sent < total and matched:
        # pace in batches of 50: publish ahead only as far as the schedule allows
        due = min(total, int((time.perf_counter() - t0) * rate) + 50)
        while sent < due:
            stamp.nanosec = sent
            publish(msg)
            sent += 1
        ahead = sent / rate - (time.perf_counter() - t0)
        if ahead > 0.0005:
            time.sleep(ahead)
    elapsed = time.perf_counter() - t0
    print(json.dumps({'index': index, 'sent': sent, 'elapsed': elapsed, 'matched': matched}),
          flush=True)
    time.sleep(0.5)  # let reliable retransmissions finish before the writer goes away
    node.destroy_node()
    rclpy.try_shutdown()


def run_rate(rate, args, workdir, domain):
    from sealab_ros.bag.reader import open_bag
    output = Path(workdir) / f'bench_{rate}.mcap'
    env = _env(domain)
    log = open(Path(workdir) / f'recorder_{rate}.log', 'w')
    recorder = subprocess.Popen(
        [sys.executable, '-m', 'sealab_ros.nodes.bag_recorder', '--ros-args',
         '-p', f'output:={output}', '-p', f'topics:=[{TOPIC}]', '-p', 'discovery_period:=0.2'],
        env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    publishers = []
    try:
        start_at = time.time() + 4.0  # all publishers start together, after matching
        per = rate / args.publishers
        for index in range(args.publishers):
            publishers.append(subprocess.Popen(
                [sys.executable, __file__, '--publisher', str(index), '--rate', str(per),
                 '--seconds', str(args.seconds), '--start-at', str(start_at),
                 '--reliability', args.reliability, '--depth', str(args.depth)],
                env=env, stdout=subprocess.PIPE, text=True, start_new_session=True))
        reports = []
        for proc in publishers:
            out, _ = proc.communicate(timeout=args.seconds + MATCH_TIMEOUT + 30)
            reports.append(json.loads(out.strip().splitlines()[-1]))
        time.sleep(1.0)
        recorder.send_signal(signal.SIGTERM)
        recorder.wait(timeout=EXIT_TIMEOUT)
    finally:
        for proc in publishers + [recorder]:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        log.close()
    sent = sum(r['sent'] for r in reports)
    pub_rate = sent / max(r['elapsed'] for r in reports)
    bag = open_bag(output)
    seen = set()
    times = []
    nbytes = 0
    for _, log_time, _, data in bag.raw_messages([TOPIC]):
        seen.add(struct.unpack_from('<iI', data, 4))
        times.append(log_time)
        nbytes += len(data)
    span = (max(times) - min(times)) * 1e-9 if len(times) > 1 else float('nan')
    recorded = len(times)
    return {
        'target': rate, 'published': sent, 'pub_rate': pub_rate, 'recorded': recorded,
        'lost': sent - len(seen), 'rec_rate': recorded / span, 'mb_s': nbytes / span / 1e6,
        'file_mb': output.stat().st_size / 1e6, 'matched': all(r['matched'] for r in reports),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rates', default='2000,5000,10000,20000,30000',
                        help='comma-separated total target rates (msg/s)')
    parser.add_argument('--seconds', type=float, default=3.0)
    parser.add_argument('--publishers', type=int, default=2)
    parser.add_argument('--reliability', choices=('reliable', 'best_effort'), default='reliable')
    parser.add_argument('--depth', type=int, default=1000, help='publisher history depth')
    parser.add_argument('--domain', type=int, default=os.getpid() % 90 + 5)
    parser.add_argument('--publisher', type=int, help=argparse.SUPPRESS)
    parser.add_argument('--rate', type=float, help=argparse.SUPPRESS)
    parser.add_argument('--start-at', type=float, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.publisher is not None:
        publisher_main(args.publisher, args.rate, args.seconds, args.start_at,
                       args.reliability, args.depth)
        return
    print(f'bag_recorder bench: sensor_msgs/Imu (316 B CDR), {args.publishers} publisher '
          f'process(es), {args.reliability}, {args.seconds:g} s per rate, {os.cpu_count()} CPUs')
    header = (f'{"target/s":>9} {"published":>9} {"pub/s":>8} {"recorded":>9} {"lost":>6} '
              f'{"rec msg/s":>9} {"MB/s":>6} {"file MB":>7}')
    print(header)
    with tempfile.TemporaryDirectory(prefix='bench_recorder_') as workdir:
        for rate in [int(r) for r in args.rates.split(',') if r]:
            r = run_rate(rate, args, workdir, args.domain)
            note = '' if r['matched'] else '  (a publisher never matched)'
            print(f'{r["target"]:>9} {r["published"]:>9} {r["pub_rate"]:>8.0f} '
                  f'{r["recorded"]:>9} {r["lost"]:>6} {r["rec_rate"]:>9.0f} {r["mb_s"]:>6.2f} '
                  f'{r["file_mb"]:>7.2f}{note}', flush=True)


if __name__ == '__main__':
    main()
