"""One error type for every refused input, with a message a user can act on."""


class InputError(ValueError):
    """Refused input: names where it came from, the field, the value and what is allowed.

    The message reads ``<source>: <field> = <value>: <allowed>``, for example
    ``config/vessels/boat.yaml: bodies.hull.mass = -3.0: must be a number > 0 (kg)``.
    """

    def __init__(self, source, field, value, allowed):
        self.source = str(source)
        self.field = str(field)
        self.value = value
        self.allowed = str(allowed)
        super().__init__(f'{self.source}: {self.field} = {value!r}: {self.allowed}')


def require_positive(source, field, value, unit=''):
    """Return ``float(value)`` if it is a finite number > 0, else raise InputError."""
    return require_range(source, field, value, low=0.0, low_inclusive=False, unit=unit)


def require_range(source, field, value, low=None, high=None, low_inclusive=True,
                  high_inclusive=True, unit=''):
    """Return ``float(value)`` if finite and within the bounds, else raise InputError."""
    import math
    suffix = f' ({unit})' if unit else ''
    parts = []
    if low is not None:
        parts.append(f'{">=" if low_inclusive else ">"} {low:g}')
    if high is not None:
        parts.append(f'{"<=" if high_inclusive else "<"} {high:g}')
    allowed = 'must be a finite number' + (' ' + ' and '.join(parts) if parts else '') + suffix
    if isinstance(value, bool):
        raise InputError(source, field, value, allowed)
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):  # OverflowError: an int beyond any float
        raise InputError(source, field, value, allowed) from None
    if not math.isfinite(number):
        raise InputError(source, field, value, allowed)
    if low is not None and (number < low or (number == low and not low_inclusive)):
        raise InputError(source, field, value, allowed)
    if high is not None and (number > high or (number == high and not high_inclusive)):
        raise InputError(source, field, value, allowed)
    return number


def require_known_fields(source, mapping, allowed, prefix=''):
    """Refuse the first key of ``mapping`` not in ``allowed`` (the field is ``prefix.key``)."""
    for key in mapping:
        if key not in allowed:
            raise InputError(source, f'{prefix}.{key}' if prefix else key, mapping[key],
                             f'unknown field; allowed: {", ".join(sorted(allowed))}')


def read_yaml_file(path, name_or_path, what):
    """``(raw, text)`` of a YAML file; a missing file or invalid YAML is an InputError."""
    import os

    import yaml
    if not os.path.isfile(path):
        raise InputError(path, 'file', name_or_path, f'no such {what}')
    with open(path, encoding='utf-8') as handle:
        text = handle.read()
    try:
        return yaml.safe_load(text), text
    except yaml.YAMLError as error:
        raise InputError(path, 'yaml', str(error).splitlines()[0], 'must be valid YAML') \
            from None
