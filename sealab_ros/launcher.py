"""Start a graph of nodes as separate processes and stop them together, without ``ros2 launch``.

For pip-only machines, where there is no ``launch`` package. Each node runs in its own process
and process group (a background job ignores SIGINT, so the launcher signals each group itself);
its output lines come out prefixed ``[name] ``. The run ends when:

- the launcher gets SIGINT, SIGTERM or SIGHUP (exit 0 if every node then stops cleanly);
- ``duration`` seconds have passed (the same);
- a node marked ``finishes`` exits 0 (a run of fixed duration: exit 0);
- a required node exits any other way: it is reported with its exit code, the others are
  stopped and the launcher exits with that code (1 for an unexpected exit 0, 128 + N for a
  death by signal N);
- except that a node marked ``respawn`` is started again after ``respawn_delay`` seconds
  instead (the others go on), unless it exited with code 2 (refused input: it would be
  refused again, so it is judged as above).

Stopping is bounded: SIGINT to every group, then SIGTERM after ``sigint_timeout``, then SIGKILL
after ``sigterm_timeout``. A second signal to the launcher skips to the next step. A node that
had to be killed makes the exit code non-zero. No rclpy here: only subprocess and selectors.
"""

from dataclasses import dataclass, field
import os
import re
import selectors
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time

LAUNCHER_PREFIX = '[launcher] '
POLL_INTERVAL = 0.05  # s between checks of the children and the stop deadline
SIGINT_TIMEOUT = 5.0  # s a node gets to stop on SIGINT (closing a bag takes a moment)
SIGTERM_TIMEOUT = 3.0  # s after SIGTERM before SIGKILL
SIGKILL_TIMEOUT = 2.0  # s to wait for the kernel after SIGKILL
STACK_DUMP_SIGNAL = signal.SIGUSR1  # sealab_ros.nodes.common.STACK_DUMP_SIGNAL
STACK_DUMP_WAIT = 0.5  # s for a node's stacks to come out before its SIGKILL
DRAIN_TIMEOUT = 1.0  # s to collect output left in the pipes after the last node ended
RESPAWN_DELAY = 1.0  # s before a respawning node is started again
EXIT_REFUSED = 2  # a node's refused-input exit: never respawned
READ_SIZE = 65536
MAX_LINE = 65536  # a longer line without newline is passed on in pieces
EXIT_FAILED = 1
_MODULE = re.compile(r'^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*(:[A-Za-z_]\w*)?$')
_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
# Run ``module:function`` as a console script would, whatever the module's __main__ block; a
# stop that comes while it is still importing (rclpy takes ~0.3 s) is a clean exit, no traceback.
_BOOTSTRAP = """import importlib, sys
name, module, function = sys.argv[1:4]
sys.argv = [name] + sys.argv[4:]
try:
    main = getattr(importlib.import_module(module), function)
except KeyboardInterrupt:
    sys.exit(0)
sys.exit(main())
"""


@dataclass(frozen=True)
class NodeSpec:
    """One process of the graph.

    ``target`` is a module (``sealab_ros.nodes.vessel_plant``, optionally ``:function``, default
    ``main``), a ``.py`` file (run by the launcher's Python) or an executable (a path, or a name
    found on PATH). ``ros_args`` follow ``--ros-args`` (added if missing); ``arguments`` come
    before it. ``finishes``: the node is expected to end; its exit 0 ends the whole run with 0.
    ``required``: its unexpected exit ends the run; a node that is not required is only
    reported and the others go on. ``respawn``: its unexpected exit (but exit code 2) starts it
    again instead. ``stop_last``: a stop sends it SIGINT only once the other nodes have ended
    (a recorder then gets what they published last), or when the stop escalates.
    """

    name: str
    target: str
    ros_args: tuple = ()
    arguments: tuple = field(default=(), kw_only=True)
    finishes: bool = field(default=False, kw_only=True)
    required: bool = field(default=True, kw_only=True)
    respawn: bool = field(default=False, kw_only=True)
    stop_last: bool = field(default=False, kw_only=True)


def as_node_spec(spec):
    """Accept a NodeSpec, ``(name, target, ros_args)`` or ``(name, target, ros_args, flags)``."""
    if isinstance(spec, NodeSpec):
        return spec
    name, target, ros_args, *rest = spec
    flags = dict(rest[0]) if rest else {}
    return NodeSpec(name, target, tuple(ros_args or ()), **flags)


def build_command(spec, python=sys.executable):
    """Return the argv list that starts ``spec``."""
    target = spec.target
    if target.endswith('.py'):
        command = [python, target]
    elif os.sep in target or os.path.isfile(target):
        command = [os.path.abspath(target)]  # Popen would look a bare name up on PATH
    elif _MODULE.match(target) and ('.' in target or ':' in target):
        module, _, function = target.partition(':')
        command = [python, '-c', _BOOTSTRAP, spec.name, module, function or 'main']
    else:
        found = shutil.which(target)
        if found is None:
            raise FileNotFoundError(f'{spec.name}: no executable or module named {target!r}')
        command = [found]
    return command + list(spec.arguments) + _ros_args(spec)


def describe_command(spec):
    """Return what a node runs, for people: its target and arguments, not the bootstrap."""
    return shlex.join([spec.target, *spec.arguments, *_ros_args(spec)])


def _ros_args(spec):
    ros_args = list(spec.ros_args)
    if ros_args and ros_args[0] != '--ros-args':
        ros_args.insert(0, '--ros-args')
    return ros_args


def describe_returncode(returncode):
    """'code 3' or 'signal SIGKILL' for a Popen.returncode."""
    if returncode is not None and returncode < 0:
        try:
            return f'signal {signal.Signals(-returncode).name}'
        except ValueError:
            return f'signal {-returncode}'
    return f'code {returncode}'


def _has_exited(pid):
    """Tell whether child ``pid`` has ended, without reaping it."""
    try:
        return os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None
    except ChildProcessError:
        return True


def cpu_seconds(pid):
    """User + system CPU seconds of process ``pid`` (running or zombie), None if unknown."""
    try:
        with open(f'/proc/{pid}/stat') as stat:
            fields = stat.read().rsplit(')', 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def launch_graph(node_specs, env=None, log_prefix=True, **options):
    """Run the nodes until the graph ends (see the module doc) and return the exit code.

    ``env`` is the children's whole environment (default: this process's). With
    ``log_prefix`` each child's stdout and stderr lines are passed on with ``[name] ``;
    without it the children write to the launcher's own streams. ``options`` go to Launcher.
    """
    return Launcher(node_specs, env=env, log_prefix=log_prefix, **options).run()


class _Child:
    """A started node: its process, its output buffers and how it ended."""

    def __init__(self, spec, process):
        self.spec = spec
        self.process = process
        self.returncode = None
        self.escalation = None  # the strongest signal the stop had to send, if past SIGINT
        self.stopped_by_us = False  # still running when the stop began
        self.abandoned = False  # survived SIGKILL (stuck in the kernel)
        self.partial = {}  # stream name -> bytes not yet ended by a newline
        self.cpu_seconds = None  # user + system CPU time, read when it ended or the run did


class Launcher:
    """The supervisor behind launch_graph, for callers that want the per-node exit codes."""

    def __init__(self, node_specs, *, env=None, log_prefix=True, duration=None,
                 python=sys.executable, sigint_timeout=SIGINT_TIMEOUT,
                 sigterm_timeout=SIGTERM_TIMEOUT, respawn_delay=RESPAWN_DELAY, stdout=None,
                 stderr=None):
        self.specs = [as_node_spec(s) for s in node_specs]
        names = [s.name for s in self.specs]
        if len(set(names)) != len(names):
            raise ValueError(f'node names must be unique, got {names}')
        if not self.specs:
            raise ValueError('no nodes to launch')
        self.env = dict(os.environ if env is None else env)
        if log_prefix:
            self.env.setdefault('PYTHONUNBUFFERED', '1')  # lines as they happen, not at exit
        self.log_prefix = log_prefix
        self.duration = duration
        self.python = python
        self.respawn_delay = respawn_delay
        self._respawns = []  # (monotonic due time, spec) of nodes to start again
        self._last = []  # stop_last children not yet sent SIGINT in this stop
        self.timeouts = {signal.SIGINT: sigint_timeout, signal.SIGTERM: sigterm_timeout,
                         signal.SIGKILL: SIGKILL_TIMEOUT}
        self.out = stdout or sys.stdout
        self.err = stderr or sys.stderr
        self.exit_codes = {}  # name -> Popen.returncode, filled as nodes end
        self.cpu_seconds = {}  # name -> CPU s of the node's process(es) up to the run's end
        self._children = []
        self._selector = None
        self._signals = []
        self._stop_reason = None
        self._result = None
        self._stage = None  # the last signal sent while stopping
        self._deadline = None

    def run(self):
        """Start every node, supervise until the graph ends, and return the exit code."""
        previous = self._install_signal_handlers()
        self._selector = selectors.DefaultSelector()
        try:
            self._start_all()
            started = time.monotonic()
            while self._alive():
                self._pump(POLL_INTERVAL)
                self._reap()
                if self._stop_reason is None:
                    self._check_triggers(started)
                    self._respawn_due()
                else:
                    self._check_stop_progress()
            self._drain()
            return self._finish()
        finally:
            self._kill_leftovers()
            self._selector.close()
            for signum, handler in previous.items():
                signal.signal(signum, handler)

    # Starting.

    def _start_all(self):
        for spec in self.specs:
            if not self._start(spec):
                return

    def _start(self, spec):
        try:
            command = build_command(spec, self.python)
            process = subprocess.Popen(
                command, env=self.env, stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE if self.log_prefix else None,
                stderr=subprocess.PIPE if self.log_prefix else None,
                start_new_session=True)  # own group: SIGINT reaches it, not the terminal's
        except OSError as error:
            self._say(f'cannot start {spec.name}: {error}')
            self._begin_stop(f'{spec.name} did not start', EXIT_FAILED)
            return False
        child = _Child(spec, process)
        self._children.append(child)
        if self.log_prefix:
            self._selector.register(process.stdout, selectors.EVENT_READ, (child, 'out'))
            self._selector.register(process.stderr, selectors.EVENT_READ, (child, 'err'))
        self._say(f'started {spec.name} (pid {process.pid}): {describe_command(spec)}')
        return True

    def _respawn_due(self):
        now = time.monotonic()
        due = [spec for at, spec in self._respawns if at <= now]
        self._respawns = [(at, spec) for at, spec in self._respawns if at > now]
        for spec in due:
            if not self._start(spec):
                return

    # Output.

    def _pump(self, timeout):
        if not self._selector.get_map():
            time.sleep(timeout)
            return
        for key, _ in self._selector.select(timeout):
            child, stream = key.data
            data = os.read(key.fd, READ_SIZE)
            if data:
                self._emit(child, stream, child.partial.get(stream, b'') + data)
            else:
                self._selector.unregister(key.fileobj)
                key.fileobj.close()
                rest = child.partial.pop(stream, b'')
                if rest:
                    self._write(stream, child.spec.name, rest)

    def _emit(self, child, stream, data):
        *lines, rest = data.split(b'\n')
        for line in lines:
            self._write(stream, child.spec.name, line)
        while len(rest) > MAX_LINE:
            self._write(stream, child.spec.name, rest[:MAX_LINE])
            rest = rest[MAX_LINE:]
        child.partial[stream] = rest

    def _write(self, stream, name, line):
        text = line.decode('utf-8', errors='replace').rstrip('\r')
        target = self.out if stream == 'out' else self.err
        try:
            target.write(f'[{name}] {text}\n')
            target.flush()
        except (OSError, ValueError):
            pass  # our own output is gone (closed pipe): the nodes still deserve a clean stop

    def _say(self, message):
        try:
            self.err.write(LAUNCHER_PREFIX + message + '\n')
            self.err.flush()
        except (OSError, ValueError):
            pass

    def _drain(self):
        # A node's last lines can still be in its pipes when it has been reaped.
        deadline = time.monotonic() + DRAIN_TIMEOUT
        while self._selector.get_map() and time.monotonic() < deadline:
            self._pump(POLL_INTERVAL)
        for child in self._children:
            for stream, rest in child.partial.items():
                if rest:
                    self._write(stream, child.spec.name, rest)
            child.partial.clear()

    # Supervision.

    def _alive(self):
        return any(c.returncode is None for c in self._children) or bool(self._respawns)

    def _reap(self):
        for child in self._children:
            if child.returncode is None and _has_exited(child.process.pid):
                # Read its CPU time while it is a zombie: poll() reaps it and /proc forgets.
                # poll() only after that: a child that ended between the check and a poll()
                # was reaped unread (once in CI: the listener missing from the CPU line).
                child.cpu_seconds = cpu_seconds(child.process.pid)
                if child.process.poll() is not None:
                    child.returncode = child.process.returncode
                    self.exit_codes[child.spec.name] = child.returncode
                    self._on_exit(child)

    def _on_exit(self, child):
        spec, code = child.spec, child.returncode
        if self._stop_reason is not None:
            return  # judged in _finish
        if spec.finishes and code == 0:
            self._begin_stop(f'{spec.name} finished', 0)
        elif spec.respawn and code != EXIT_REFUSED:
            self._say(f'{spec.name} exited with {describe_returncode(code)}: starting it again '
                      f'in {self.respawn_delay:g} s')
            self._respawns.append((time.monotonic() + self.respawn_delay, spec))
        elif not spec.required:
            self._say(f'{spec.name} exited with {describe_returncode(code)} '
                      '(not required: the others go on)')
            if not self._alive():
                clean = all(c.returncode == 0 for c in self._children)
                self._begin_stop('no node left', 0 if clean else EXIT_FAILED)
        else:
            self._say(f'{spec.name} exited unexpectedly with {describe_returncode(code)}')
            if code is None or code == 0:
                result = EXIT_FAILED
            elif code < 0:
                result = 128 - code
            else:
                result = code
            self._begin_stop(f'{spec.name} exited', result)

    def _check_triggers(self, started):
        if self._signals:
            signum = self._signals.pop(0)
            self._begin_stop(f'got {signal.Signals(signum).name}', 0)
        elif self.duration is not None and time.monotonic() - started >= self.duration:
            self._begin_stop(f'duration of {self.duration:g} s reached', 0)

    def _record_cpu(self):
        # CPU used up to the run's end, not the stop: what a bench of the run wants to know.
        for child in self._children:
            if child.returncode is None:
                child.cpu_seconds = cpu_seconds(child.process.pid)
            if child.cpu_seconds is not None:
                self.cpu_seconds[child.spec.name] = (
                    self.cpu_seconds.get(child.spec.name, 0.0) + child.cpu_seconds)
        if self.cpu_seconds:
            listed = ', '.join(f'{name} {sec:.2f}' for name, sec in self.cpu_seconds.items())
            self._say(f'cpu seconds per node during the run: {listed}')

    def _begin_stop(self, reason, result):
        self._record_cpu()
        self._stop_reason = reason
        self._respawns = []
        self._result = result
        running = [c for c in self._children if c.returncode is None]
        for child in running:
            child.stopped_by_us = True
        if running:
            self._say(f'{reason}: stopping {", ".join(c.spec.name for c in running)}')
        self._last = [c for c in running if c.spec.stop_last]
        self._send(signal.SIGINT, skip=self._last)

    def _send(self, signum, skip=()):
        self._stage = signum
        self._deadline = time.monotonic() + self.timeouts[signum]
        for child in self._children:
            if child.returncode is not None or child in skip:
                continue
            if signum != signal.SIGINT:
                child.escalation = signum
            try:
                os.killpg(child.process.pid, signum)
            except (ProcessLookupError, PermissionError):
                pass  # already gone between poll() and here

    def _check_stop_progress(self):
        if self._last and all(c.returncode is not None for c in self._children
                              if c not in self._last):
            last, self._last = self._last, []
            for child in last:  # the others are gone: now the stop_last nodes
                try:
                    os.killpg(child.process.pid, signal.SIGINT)
                except (ProcessLookupError, PermissionError):
                    pass
            self._deadline = time.monotonic() + self.timeouts[signal.SIGINT]
        if self._signals:  # impatient user: go to the next step now
            self._signals.clear()
            self._deadline = 0.0
        if time.monotonic() < self._deadline:
            return
        running = [c.spec.name for c in self._children if c.returncode is None]
        if self._stage == signal.SIGINT:
            self._say(f'{", ".join(running)} did not stop within '
                      f'{self.timeouts[signal.SIGINT]:g} s of SIGINT: sending SIGTERM')
            self._last = []
            self._send(signal.SIGTERM)
        elif self._stage == signal.SIGTERM:
            self._say(f'{", ".join(running)} did not stop within '
                      f'{self.timeouts[signal.SIGTERM]:g} s of SIGTERM: asking for their '
                      f'stacks ({STACK_DUMP_SIGNAL.name}), then sending SIGKILL')
            self._ask_for_stacks()
            self._send(signal.SIGKILL)
        else:
            self._say(f'{", ".join(running)} still running after SIGKILL: giving up on them')
            for child in self._children:
                if child.returncode is None:
                    child.returncode = -signal.SIGKILL  # leave the loop
                    child.abandoned = True
                    self.exit_codes[child.spec.name] = None

    def _ask_for_stacks(self):
        """Make each running node print its threads' stacks (a sealab node prints them from a
        C handler, even with its main thread stuck holding the GIL), and pass them on."""
        running = [c for c in self._children if c.returncode is None]
        for child in running:
            try:
                os.kill(child.process.pid, STACK_DUMP_SIGNAL)
            except (ProcessLookupError, PermissionError):
                pass
        deadline = time.monotonic() + STACK_DUMP_WAIT
        while running and time.monotonic() < deadline:
            self._pump(POLL_INTERVAL)

    def _finish(self):
        result = self._result if self._result is not None else 0
        for child in self._children:
            if not child.stopped_by_us:
                continue  # ended the run, or was reported when it ended before
            if child.abandoned:
                self._say(f'{child.spec.name} (pid {child.process.pid}) could not be stopped')
            elif child.escalation == signal.SIGKILL:
                self._say(f'{child.spec.name} had to be killed')
            elif child.returncode not in (0, -signal.SIGINT, -signal.SIGTERM):
                how = describe_returncode(child.returncode)
                self._say(f'{child.spec.name} stopped with {how}')
            else:
                continue
            result = result or EXIT_FAILED
        self._say(f'all nodes stopped ({self._stop_reason}); exit code {result}')
        return result

    def _kill_leftovers(self):
        # Only reached with live children if run() itself failed: never leave orphans.
        for child in self._children:
            if child.process.poll() is None:
                try:
                    os.killpg(child.process.pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
                try:
                    child.process.wait(SIGKILL_TIMEOUT)
                except subprocess.TimeoutExpired:
                    pass
            for stream in (child.process.stdout, child.process.stderr):
                if stream is not None and not stream.closed:
                    stream.close()

    # Signals to the launcher itself.

    def _install_signal_handlers(self):
        if threading.current_thread() is not threading.main_thread():
            return {}  # only the main thread may; the caller then stops us some other way
        previous = {}
        for signum in _STOP_SIGNALS:
            previous[signum] = signal.signal(signum, self._on_signal)
        return previous

    def _on_signal(self, signum, frame):
        self._signals.append(signum)  # acted on in the loop, not in the handler
