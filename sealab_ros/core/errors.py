"""One error type for every refused input, with a message a user can act on."""
import functools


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
    # A quoted '43' or a bool is a typing slip in a file: refused, not read as a number.
    if isinstance(value, (bool, str, bytes)):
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


@functools.lru_cache(maxsize=None)
def _unique_key_loader():
    """A yaml SafeLoader that refuses a mapping key given twice (safe_load keeps the last);
    built once."""
    import yaml

    class UniqueKeyLoader(yaml.SafeLoader):
        pass

    def construct_mapping(loader, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            if key_node.tag == 'tag:yaml.org,2002:merge':
                continue    # '<<: *anchor' merges keys that the explicit ones may override
            key = loader.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:   # an unhashable key: the base constructor says so
                break
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    None, None, f'duplicate key {key!r}', key_node.start_mark)
            seen.add(key)
        return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)

    UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                                    construct_mapping)
    return UniqueKeyLoader


def load_yaml_text(text, source):
    """Parse YAML ``text``; invalid YAML or a key given twice is an InputError of ``source``."""
    import yaml
    try:
        return yaml.load(text, Loader=_unique_key_loader())  # noqa: S506 (a SafeLoader)
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None)
        what = getattr(error, 'problem', None) or str(error).splitlines()[0]
        if mark is not None:
            what = f'{what} at line {mark.line + 1}, column {mark.column + 1}'
        raise InputError(source, 'yaml', what,
                         'must be valid YAML, each key once per mapping') from None


def read_yaml_file(path, name_or_path, what):
    """``(raw, text)`` of a YAML file; a missing or unreadable file, text that is not UTF-8,
    invalid YAML or a key given twice is an InputError."""
    import os
    if not os.path.isfile(path):
        raise InputError(path, 'file', name_or_path, f'no such {what}')
    try:
        with open(path, encoding='utf-8') as handle:
            text = handle.read()
    except UnicodeDecodeError as error:
        raise InputError(path, 'encoding', f'byte {error.object[error.start]:#04x} at '
                         f'offset {error.start}', f'a {what} must be UTF-8 text') from None
    except OSError as error:
        raise InputError(path, 'file', name_or_path, f'cannot be read ({error.strerror})') \
            from None
    return load_yaml_text(text, path), text
