"""Hull geometry for the BEM mesh: the ``hull_geometry`` section of a vessel file.

One entry per body whose hydrodynamic coefficients are computed::

    hull_geometry:
      pontoon:                      # a name of the geometry (the cache file holds one)
        body: pontoon_left          # its dofs are about this body's cg; mesh centred under it
        file: rescue_catamaran.hydro.npz   # cache, next to the vessel file
        shape: horizontal_cylinder  # axis along x
        radius: 0.125               # m
        length: 3.5                 # m, along the axis (flat ends)
        draft: 0.125                # m, keel depth below still water (radius = half immersed)
        panel_size: 0.03            # m, target panel edge of the mesh
        frequencies: [0.2, 20.0, 40]   # rad/s: first, last, count (geometric spacing)

``shape: sphere`` (``radius``, ``draft``) gives the hemisphere of the validation when the draft
equals the radius. Coordinates are the body's own: the mesh is centred on the body's cg in x and
y, and the coefficients are about that point (heave, roll, pitch).
"""
import math

from sealab_ros.core.errors import InputError, require_positive, require_range

SHAPES = ('horizontal_cylinder', 'sphere')
_FIELDS = {
    'horizontal_cylinder': ('radius', 'length', 'draft'),
    'sphere': ('radius', 'draft'),
}
DEFAULT_FREQUENCIES = (0.2, 20.0, 40)


def parse_hull_geometry(raw, source, body_names, vessel_name, where='hull_geometry'):
    """Validate the ``hull_geometry`` mapping into ``{name: dict}``.

    Each entry also gets ``body`` (a name in ``body_names``) and ``file`` (default
    ``VESSEL.NAME.hydro.npz``), a plain file name resolved next to the vessel file.
    """
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise InputError(source, where, raw, 'must be a mapping of geometry name -> shape')
    out = {}
    for name, spec in raw.items():
        here = f'{where}.{name}'
        if not isinstance(spec, dict):
            raise InputError(source, here, spec, 'must be a mapping with a shape')
        spec = dict(spec)
        body = spec.pop('body', None)
        if body not in body_names:
            raise InputError(source, f'{here}.body', body,
                             f'must name a body: {", ".join(sorted(body_names))}')
        file_name = spec.pop('file', f'{vessel_name}.{name}.hydro.npz')
        if (not isinstance(file_name, str) or not file_name.endswith('.npz')
                or '/' in file_name or '\\' in file_name):
            raise InputError(source, f'{here}.file', file_name,
                             'must be a file name ending in .npz (kept next to the vessel file)')
        shape = parse_shape(spec, source, here)
        shape.update(body=str(body), file=file_name)
        out[str(name)] = shape
    return out


def parse_shape(spec, source, where):
    """Validate one hull shape (see the module docstring for the fields)."""
    if not isinstance(spec, dict):
        raise InputError(source, where, spec, 'must be a mapping with a shape')
    shape = spec.get('shape')
    if shape not in SHAPES:
        raise InputError(source, f'{where}.shape', shape, f'must be one of: {", ".join(SHAPES)}')
    allowed = {'shape', 'panel_size', 'frequencies', 'description', *_FIELDS[shape]}
    for key in spec:
        if key not in allowed:
            raise InputError(source, f'{where}.{key}', spec[key],
                             f'unknown field; allowed: {", ".join(sorted(allowed))}')
    out = {'shape': shape}
    for key in _FIELDS[shape]:
        if key not in spec:
            raise InputError(source, f'{where}.{key}', None, 'is required (m)')
        out[key] = require_positive(source, f'{where}.{key}', spec[key], 'm')
    # Fully submerged or emerged bodies have no waterplane: the hydrostatics of the cache and
    # the lid against irregular frequencies both assume the body pierces the surface.
    depth = 2.0 * out['radius']
    if not 0.0 < out['draft'] < depth:
        raise InputError(source, f'{where}.draft', spec['draft'],
                         f'must lie in (0, {depth:g}) m: the hull must pierce the water surface')
    size = spec.get('panel_size', out['radius'] / 4.0)
    out['panel_size'] = require_range(source, f'{where}.panel_size', size,
                                      low=out['radius'] / 50.0, high=out['radius'],
                                      unit='m, between radius/50 and radius')
    freq = spec.get('frequencies', list(DEFAULT_FREQUENCIES))
    if (not isinstance(freq, (list, tuple)) or len(freq) != 3
            or isinstance(freq[2], bool) or not isinstance(freq[2], int)):
        raise InputError(source, f'{where}.frequencies', freq,
                         'must be [first, last, count]: rad/s, rad/s, an integer >= 4')
    first = require_positive(source, f'{where}.frequencies[0]', freq[0], 'rad/s')
    last = require_range(source, f'{where}.frequencies[1]', freq[1], low=first,
                         low_inclusive=False, high=200.0, unit='rad/s, > first')
    if not 4 <= freq[2] <= 400:
        raise InputError(source, f'{where}.frequencies[2]', freq[2], 'must be 4..400 samples')
    out['frequencies'] = (first, last, int(freq[2]))
    return out


def waterplane_area(shape):
    """Waterplane area (m^2) of a shape: the long-wave limit of the heave excitation / (rho g)."""
    r, d = shape['radius'], shape['draft']
    half_chord = math.sqrt(max(r * r - (r - d) ** 2, 0.0))
    if shape['shape'] == 'sphere':
        return math.pi * half_chord ** 2
    return 2.0 * half_chord * shape['length']
