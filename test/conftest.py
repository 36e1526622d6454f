"""Test-wide settings: single-threaded BLAS before numpy loads (see sealab_ros/__init__.py);
fixtures shared by the process tests."""
import os

for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

import pytest  # noqa: E402  (after the BLAS settings, as numpy may come in with it)


@pytest.fixture
def processes():
    """A list the test appends its RunningProcess objects to; each is cleaned up (its process
    group stopped) after the test, pass or fail."""
    started = []
    yield started
    for process in started:
        process.cleanup()
