"""Checks of the ``sealab`` command-line options that every verb shares (``--duration``,
``--out``): refused with an InputError naming the option, before any work starts."""
import math
import os

from sealab_ros.core.errors import InputError


def check_duration(value, flag='--duration'):
    """``value`` (s) if None or a finite number > 0, else an InputError of ``flag``."""
    if value is not None and not (math.isfinite(value) and value > 0.0):
        raise InputError(flag, 'seconds', value,
                         "must be a finite number of seconds > 0 (leave it out for the file's)")
    return value


def output_folder(out, flag='--out'):
    """Make the folder ``out`` (an existing one is fine); a file there, or a path that cannot be
    made, is an InputError of ``flag``."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise InputError(flag, 'folder', out, 'is a file; give a folder (it is made if missing)')
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as error:
        raise InputError(flag, 'folder', out, f'cannot be made ({error.strerror})') from None
    return out
