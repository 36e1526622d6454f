"""Test-wide settings: single-threaded BLAS before numpy loads (see sealab_ros/__init__.py);
fixtures shared by the process tests."""
import os

for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

import pytest  # noqa: E402  (after the BLAS settings, as numpy may come in with it)

from sealab_ros.graph import localhost_only_env  # noqa: E402

# Fast DDS reads its default profile once per process: any participant this process makes
# (the tests' own nodes) is on loopback over UDP, as ros_env puts the child processes.
_dds_env = localhost_only_env(os.environ)
for _var in set(os.environ) - set(_dds_env):
    del os.environ[_var]
os.environ.update(_dds_env)


@pytest.fixture
def processes():
    """A list the test appends its RunningProcess objects to; each is cleaned up (its process
    group stopped) after the test, pass or fail."""
    started = []
    yield started
    for process in started:
        process.cleanup()
