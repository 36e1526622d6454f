"""Helpers for tests that run real nodes in separate processes.

Every test gets its own ROS_DOMAIN_ID, localhost-only discovery and UDP transport on 127.0.0.1
(sealab_ros.graph.localhost_only_env: no shared memory, which can discover peers and then
carry no data in a container, and can hold up a writer whose reader was killed); every wait is
bounded and every process started here is in its own process group, so a finally can always end it.
"""

import os
from pathlib import Path
import random
import re
import signal
import subprocess
import sys
import threading
import time
import xml.etree.ElementTree as ET

from sealab_ros.graph import LOCALHOST_UDP_PROFILE, localhost_only_env

REPO_ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).resolve().parent / 'fixtures'
PYTHON = sys.executable
STOP_TIMEOUT = 5.0  # s per escalation step when a test cleans up
# Domain IDs 0..101 are safe on Linux; a pid-seeded order keeps parallel test runs apart.
# SEALAB_TEST_DOMAINS=LOW-HIGH (inclusive) confines a run to its own range, so that test runs
# started at the same time on one machine can never meet.
# Under pytest-xdist each worker takes every k-th id of the range (worker gwN of k: ids
# LOW + N, LOW + N + k, ...), so two workers never share a domain either.
_LOW, _HIGH = (int(v) for v in os.environ.get('SEALAB_TEST_DOMAINS', '0-101').split('-'))
_WORKER = re.fullmatch(r'gw(\d+)', os.environ.get('PYTEST_XDIST_WORKER', ''))
_WORKERS = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1')) if _WORKER else 1
_OWN_IDS = range(_LOW + (int(_WORKER.group(1)) % _WORKERS if _WORKER else 0), _HIGH + 1,
                 _WORKERS)
if not _OWN_IDS:
    raise RuntimeError(f'SEALAB_TEST_DOMAINS={_LOW}-{_HIGH} leaves no domain id for each of '
                       f'{_WORKERS} test workers')
_DOMAIN_IDS = random.Random(os.getpid()).sample(_OWN_IDS, len(_OWN_IDS))
_next_domain = [0]
#: What decides where a node's DDS participant looks for peers and how it sends.
DDS_ENV_NAMES = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS',
                 'ROS_LOCALHOST_ONLY', 'FASTDDS_BUILTIN_TRANSPORTS',
                 'FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                 'RMW_IMPLEMENTATION', 'ROS_LOG_DIR')
_STARTED_PID = re.compile(r'\[launcher\] started (\S+) \(pid (\d+)\)')


def next_domain_id():
    """Return a ROS_DOMAIN_ID not yet used by this test process."""
    domain_id = _DOMAIN_IDS[_next_domain[0] % len(_DOMAIN_IDS)]
    _next_domain[0] += 1
    return domain_id


def ros_env(domain_id=None, *, log_dir=None, extra=None):
    """Return an environment for child nodes, isolated on its own domain and on loopback."""
    # Loopback only, over UDP: not the LOCALHOST range, which brings in shared memory (see
    # localhost_only_env: a SIGKILLed reader's shared-memory port can hold up its writers).
    env = localhost_only_env(os.environ)
    env['ROS_DOMAIN_ID'] = str(next_domain_id() if domain_id is None else domain_id)
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    env['PYTHONPATH'] = os.pathsep.join(
        p for p in (str(REPO_ROOT), env.get('PYTHONPATH', '')) if p)
    if log_dir is not None:
        env['ROS_LOG_DIR'] = str(log_dir)  # keep ~/.ros/log clean
    env.update(extra or {})
    return env


#: Fast DDS profiles' XML namespace.
FASTDDS_XML_NS = {'dds': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
SMALL_RECEIVE_BUFFER = 30000   # bytes: two or three 20 kB datagrams


def small_receive_buffer_profile(path):
    """Write LOCALHOST_UDP_PROFILE with a SMALL_RECEIVE_BUFFER UDP receive buffer (and
    messages to match, as Fast DDS requires) to ``path``: a burst of 20 kB datagrams overflows
    it and the kernel drops some, a loss to test repairs with (there is no netem here)."""
    ET.register_namespace('', FASTDDS_XML_NS['dds'])
    tree = ET.parse(LOCALHOST_UDP_PROFILE)
    transport = tree.getroot().find('dds:profiles/dds:transport_descriptors/'
                                    'dds:transport_descriptor', FASTDDS_XML_NS)
    for name in ('receiveBufferSize', 'maxMessageSize'):
        ET.SubElement(transport, f'{{{FASTDDS_XML_NS["dds"]}}}{name}').text = str(
            SMALL_RECEIVE_BUFFER)
    tree.write(path, xml_declaration=True, encoding='UTF-8')
    return str(path)


def fixture(name):
    """Absolute path of a script in test/fixtures."""
    return str(FIXTURES / name)


def wait_for(predicate, timeout, interval=0.05):
    """Poll ``predicate`` until it is true or ``timeout`` seconds pass; return its last value."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value or time.monotonic() >= deadline:
            return value
        time.sleep(interval)


def process_gone(pid):
    """Tell whether ``pid`` no longer runs (a zombie waiting for its parent is gone)."""
    try:
        with open(f'/proc/{pid}/stat') as stat:
            return stat.read().rsplit(')', 1)[1].split()[0] in ('Z', 'X')
    except FileNotFoundError:
        return True
    except OSError:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        return False


class RunningProcess:
    """A child in its own process group whose stdout and stderr are collected as lines."""

    def __init__(self, command, env, cwd=None):
        self.command = [str(c) for c in command]
        self.process = subprocess.Popen(
            self.command, env=env, cwd=cwd, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
        self.pid = self.process.pid
        self._lock = threading.Lock()
        self._lines = []  # (stream, text)
        self._readers = [
            threading.Thread(target=self._read, args=(self.process.stdout, 'out'), daemon=True),
            threading.Thread(target=self._read, args=(self.process.stderr, 'err'), daemon=True),
        ]
        for reader in self._readers:
            reader.start()

    def _read(self, pipe, stream):
        for raw in iter(pipe.readline, b''):
            with self._lock:
                self._lines.append((stream, raw.decode('utf-8', errors='replace').rstrip('\n')))
        pipe.close()

    def lines(self, stream=None):
        """Lines so far, from 'out', 'err' or both."""
        with self._lock:
            return [text for s, text in self._lines if stream in (None, s)]

    def text(self, stream=None):
        """Output so far as one string."""
        return '\n'.join(self.lines(stream))

    def wait_for_output(self, needle, timeout):
        """Wait until a line contains ``needle`` (str) or matches it (compiled regex)."""
        def found():
            for line in self.lines():
                if (needle.search(line) if hasattr(needle, 'search') else needle in line):
                    return line
            return None
        return wait_for(found, timeout)

    def wait(self, timeout):
        """Exit code, or None if still running after ``timeout`` seconds."""
        try:
            code = self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            return None
        for reader in self._readers:
            reader.join(timeout=2.0)
        return code

    def signal(self, signum):
        """Send ``signum`` to the process itself (not its group)."""
        if self.process.poll() is None:
            os.kill(self.pid, signum)

    def started_pids(self):
        """{name: pid} of the nodes a launcher says it started."""
        pids = {}
        for line in self.lines('err'):
            match = _STARTED_PID.search(line)
            if match:
                pids[match.group(1)] = int(match.group(2))
        return pids

    def cleanup(self):
        """End this process and anything a launcher in it started: for a test's finally."""
        stop_process_group(self.process)
        kill_process_groups(self.started_pids().values())
        for reader in self._readers:
            reader.join(timeout=2.0)


def stop_process_group(process, timeout=STOP_TIMEOUT):
    """SIGINT, then SIGTERM, then SIGKILL to a child's group, each step bounded."""
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        if process.poll() is not None:
            break
        try:
            os.killpg(process.pid, signum)
        except ProcessLookupError:
            break
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            continue
    # Grandchildren that outlived the leader (just reaped: its pid is not reused yet).
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def kill_process_groups(pids):
    """SIGKILL the process groups led by ``pids`` whose leader still runs."""
    for pid in pids:
        if process_gone(pid):
            continue  # ended and reaped by its parent; the pid may belong to someone else now
        try:
            os.killpg(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def start_launcher(nodes, env, **options):
    """Run test/fixtures/launch_driver.py with node specs [(name, target, ros_args, flags)]."""
    import json
    config = json.dumps({'nodes': [list(n) for n in nodes], 'options': options})
    return RunningProcess([PYTHON, fixture('launch_driver.py'), config], env)


def use_dds_env(monkeypatch, env):
    """Give this process the DDS variables (DDS_ENV_NAMES) of ``env``, a ``ros_env``, through
    ``monkeypatch`` (undone after the test): its own nodes then discover as the children do."""
    for key in DDS_ENV_NAMES:
        if key in env:
            monkeypatch.setenv(key, env[key])
        else:
            monkeypatch.delenv(key, raising=False)


def init_isolated_context(domain_id, monkeypatch, log_dir=None):
    """An initialised rclpy Context on ``domain_id`` that discovers as the test's child
    processes do: the DDS variables of ``ros_env`` (DDS_ENV_NAMES) are set through ``monkeypatch``
    first (undone after the test), and rclpy installs no signal handlers (Ctrl-C stays
    pytest's). The caller shuts it down (``rclpy.try_shutdown(context=...)``)."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    use_dds_env(monkeypatch, ros_env(domain_id, log_dir=log_dir))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    return context


class InProcessNode:
    """The test's own rclpy node on ``domain_id``, in a context of its own, spun by a thread.

    The DDS variables of ``ros_env`` (DDS_ENV_NAMES) are set through ``monkeypatch`` first, so the
    node discovers exactly like the child processes of the test. ``close()`` shuts it down.
    """

    def __init__(self, domain_id, monkeypatch, log_dir, name, namespace=None):
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        self.context = init_isolated_context(domain_id, monkeypatch, log_dir)
        self.node = Node(name, namespace=namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.received = {}
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        try:
            self.executor.spin()
        except Exception:  # the context shut down under it at teardown
            pass

    def listen(self, msg_type, topic, qos):
        """Subscribe (once) and collect every message on ``topic``; return the list (grows)."""
        if topic in self.received:
            return self.received[topic]
        messages = self.received.setdefault(topic, [])

        def keep(msg):
            with self.lock:
                messages.append(msg)
        self.node.create_subscription(msg_type, topic, keep, qos)
        return messages

    def messages(self, topic):
        with self.lock:
            return list(self.received.get(topic, []))

    def count(self, topic):
        with self.lock:
            return len(self.received.get(topic, []))

    def close(self):
        import rclpy
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self.thread.join(timeout=5.0)


def steal_per_cpu():
    """{cpu: s of steal time so far} from /proc/stat (empty where there is none): the time the
    hypervisor took a vCPU away, which holds up whatever ran there and nothing else."""
    ticks = os.sysconf('SC_CLK_TCK')
    try:
        with open('/proc/stat') as stat:
            lines = [line.split() for line in stat if re.match(r'cpu\d+ ', line)]
    except OSError:
        return {}
    # Fields after the name: user nice system idle iowait irq softirq steal ...
    return {fields[0]: int(fields[8]) / ticks for fields in lines if len(fields) > 8}


def most_steal_since(before):
    """The most steal time (s) any CPU had since ``before`` (a steal_per_cpu() reading)."""
    after = steal_per_cpu()
    return max((after[cpu] - before.get(cpu, after[cpu]) for cpu in after), default=0.0)
