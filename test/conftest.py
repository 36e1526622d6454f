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


@pytest.hookimpl(wrapper=True)
def pytest_collection_modifyitems(config, items):
    """Groups for ``pytest -n N --dist loadgroup`` (README's test command): every test that
    starts DDS participants (marked ``ros``) runs in one worker, one at a time, as in a serial
    run, so no two node graphs share the two cores; the others run by module, so a module's
    cached runs are made once, in parallel with the DDS tests."""
    for item in items:
        group = 'dds' if item.get_closest_marker('ros') else item.module.__name__
        item.add_marker(pytest.mark.xdist_group(group))
    result = yield
    # pytest-xdist marks the groups by suffixing the node ids, which pytest 9.2 no longer lets
    # it do (xdist issue 1386): the tests then spread as if ungrouped, silently.
    if os.environ.get('PYTEST_XDIST_WORKER') and config.getvalue('loadgroup'):
        ungrouped = [item.nodeid for item in items if '@' not in item.nodeid]
        if ungrouped:
            raise pytest.UsageError(
                f'--dist loadgroup did not group {len(ungrouped)} tests ({ungrouped[0]}): '
                'install the pytest that requirements-test.txt pins')
    return result
