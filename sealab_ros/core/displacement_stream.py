"""Stamped samples into ``StreamingDisplacement``: the guards a node needs, without rclpy.

The core ``StreamingDisplacement`` assumes one uniform record. Messages can arrive with NaN,
out of order, off the sampling grid or after a gap; ``StampedDisplacement`` decides for each
sample (by its stamp in integer nanoseconds) before anything reaches the filters:

- ``nonfinite``: NaN or inf value, refused;
- ``out_of_range``: a finite acceleration beyond ``MAX_ACCELERATION`` (1000 g, beyond any
  accelerometer's full scale), refused: one such sample would swamp the filters' output for
  the rest of the segment (1e300 once left 1400 of 2250 outputs near 1e298);
- ``out_of_order``: stamp not after the last accepted one (late or duplicate), refused;
- ``off_grid``: after the last one but earlier than one sample period later, refused;
- ``gap``: later than one period (one or more samples missing). The filters need a uniform
  record, so the current segment ends there: it is flushed (its tail gets the record-end edge
  treatment) and a new segment starts from this sample, with fresh filter state and its
  displacement starting again at 0. A segment too short for the filters' padding is dropped.

A sample is on time when its stamp is within ``GRID_TOLERANCE`` of a period after the previous
one. Each emitted sample carries the stamp of the input sample it refers to, so a receiver sees
the latency as stamp against clock.
"""

from collections import deque
from typing import NamedTuple

import numpy as np

from sealab_ros.core.displacement import StreamingDisplacement
from sealab_ros.core.errors import InputError, require_positive

SOURCE = 'StampedDisplacement'
NS_PER_S = 1_000_000_000
GRID_TOLERANCE = 1e-3     # of a period: stamps are rounded to 1 ns, a period is >= 1 ms
MAX_ACCELERATION = 1.0e4  # m/s^2: 1000 g, beyond any accelerometer's full scale
VERDICTS = ('accepted', 'nonfinite', 'out_of_range', 'out_of_order', 'off_grid', 'gap')


class StampedOutput(NamedTuple):
    """Emitted samples: stamps (int ns), displacement (m) and filtered velocity (m/s)."""

    stamps_ns: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray


def _empty():
    return StampedOutput(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0))


def _join(outputs):
    outputs = [o for o in outputs if o.stamps_ns.size]
    if not outputs:
        return _empty()
    return StampedOutput(*(np.concatenate(parts) for parts in zip(*outputs)))


class StampedDisplacement:
    """One accelerometer channel, sample by sample with stamps, to displacement.

    ``fs``: the sampling rate the stamps must follow (Hz). ``stream_kwargs`` go to
    ``StreamingDisplacement`` (window_s, hop_s, lowpass_hz, highpass_hz, order, ...).
    ``push(stamp_ns, value)`` returns ``(verdict, StampedOutput)``; ``flush()`` ends the
    record. ``counts`` holds how many samples got each verdict and how many were dropped.
    """

    def __init__(self, fs, **stream_kwargs):
        self.fs = require_positive(SOURCE, 'fs', fs, unit='Hz')
        self.stream = StreamingDisplacement(self.fs, **stream_kwargs)
        self.period_ns = int(round(NS_PER_S / self.fs))
        self._tolerance_ns = max(1, int(GRID_TOLERANCE * self.period_ns))
        self._min_segment = self.stream.padlen + 1   # shorter cannot be zero-phase filtered
        self.latency_s = self.stream.latency_s
        self.counts = dict.fromkeys(VERDICTS + ('dropped', 'segments'), 0)
        self._last_ns = None
        self._pending = deque()       # stamps of accepted samples not yet emitted
        self._segment_samples = 0

    def push(self, stamp_ns, value):
        """Judge one sample; feed it only if accepted. Returns (verdict, emitted samples)."""
        if not isinstance(stamp_ns, (int, np.integer)) or isinstance(stamp_ns, bool):
            raise InputError(SOURCE, 'stamp_ns', stamp_ns, 'must be an integer (ns)')
        stamp_ns = int(stamp_ns)
        try:
            x = float(value)
        except (TypeError, ValueError):
            x = float('nan')
        if not np.isfinite(x):
            return self._count('nonfinite'), _empty()
        if abs(x) > MAX_ACCELERATION:
            return self._count('out_of_range'), _empty()
        out = _empty()
        verdict = 'accepted'
        if self._last_ns is not None:
            step = stamp_ns - self._last_ns
            if step <= 0:
                return self._count('out_of_order'), _empty()
            if step < self.period_ns - self._tolerance_ns:
                return self._count('off_grid'), _empty()
            if step > self.period_ns + self._tolerance_ns:
                verdict = 'gap'
                out = self._end_segment()
        if self._segment_samples == 0:
            self.counts['segments'] += 1
        self._count(verdict)
        self._last_ns = stamp_ns
        self._pending.append(stamp_ns)
        self._segment_samples += 1
        return verdict, _join([out, self._emit(self.stream.process(np.array([x])))])

    def flush(self):
        """End of record: emit everything still held (the end gets the offline edge treatment)."""
        return self._end_segment()

    def _count(self, verdict):
        self.counts[verdict] += 1
        return verdict

    def _end_segment(self):
        out = _empty()
        if self._segment_samples >= self._min_segment:
            out = self._emit(self.stream.flush())
        elif self._segment_samples:
            self.counts['dropped'] += len(self._pending)   # too short to filter at all
        self._pending.clear()
        self.stream.reset()
        self._segment_samples = 0
        return out

    def _emit(self, stream_out):
        n = stream_out.displacement.shape[0]
        stamps = np.array([self._pending.popleft() for _ in range(n)], dtype=np.int64)
        return StampedOutput(stamps, stream_out.displacement.reshape(n),
                             stream_out.velocity.reshape(n))
