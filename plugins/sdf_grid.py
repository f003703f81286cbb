"""sdf_grid: a grid of signed distance values (Mitsuba's ``sdfgrid`` data), sphere-traced.

============== ======== ==============================================================
``data``       tensor   the values ``data[z, y, x]``: an ``mi.TensorXf`` of shape (Z, Y, X)
                        or (Z, Y, X, 1), at least 2 samples per axis (from Python:
                        ``mi.load_dict``, which refuses a NumPy array: wrap it,
                        ``mi.TensorXf(array)``)
``filename``   string   or a file: Mitsuba's grid volume ``.vol`` (as ``sdfgrid`` reads it)
                        or a NumPy ``.npy``
============== ======== ==============================================================

Exactly one of ``data`` and ``filename``. Plus the parameters every SDF shape takes
(``center``, ``to_world``, ``bsdf``, the distortion, the remap and the modifiers; see
``sdf_shape``). The grid is vertex-centred over the unit cube [0, 1]^3 of the shape's frame
(q = (inverse of to_world)(p) - center, so with ``center`` at its default 0 the cube is that of
the object frame, as ``sdfgrid``'s): the value at index i along an axis sits at i / (res - 1).
The same data and ``to_world`` as an ``sdfgrid`` give the same surface.

Distance: the trilinear interpolant of the values, extended outside the cube and clipped at its
faces so that it is a safe bound everywhere; its Lipschitz factor is measured from the data
(the largest gradient of the interpolant over the cells), so a grid that is not a distance
field is traced safely too (``mitsdf.shapes.grid``, which derives both). Normals are the interpolant's
gradient; uv is the box's (``sdf_box``'s ``cube`` layout on the unit cube).

``mi.traverse``: ``data`` (an ``mi.TensorXf`` of the shape given; ``.vol`` files give (Z, Y,
X, 1)) is differentiable: interior derivatives, and silhouettes under ``sdf_path``'s ``warp``.
An edit may change the resolution (another kernel). Refused at load and at an edit, naming the
plugin and the part: not exactly one of ``data`` and ``filename``, a file that is not ``.vol``
or ``.npy`` or cannot be read, a shape other than (Z, Y, X) or (Z, Y, X, 1), fewer than 2
samples on an axis, non-finite values, and a grid with no zero crossing (all values of one
sign: nothing to hit, or a solid cube; ``sdfgrid`` needs a voxel with both signs too).

.. code-block:: python

    x = np.linspace(0, 1, 64)
    z, y, x = np.meshgrid(x, x, x, indexing="ij")
    data = np.sqrt((x - .5) ** 2 + (y - .5) ** 2 + (z - .5) ** 2) - 0.4
    scene = mi.load_dict({"type": "scene",
                          "g": {"type": "sdf_grid", "data": mi.TensorXf(data)}})

.. code-block:: xml

    <shape type="sdf_grid">
        <string name="filename" value="bunny.vol"/>
        <transform name="to_world"><translate value="-0.5, -0.5, -0.5"/></transform>
    </shape>
"""

import itertools

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf.platform.props import fail
from mitsdf.plugins.sdf_shape import SDFShape
from mitsdf.shapes import grid
from mitsdf.shapes.model import Core, scalars

_uids = itertools.count()
_fields = {}        # resolution -> the distance function (one kernel per resolution)


class GridData:
    """The ``data`` parameter as ``SDFShape`` reads its primitives' (``Param``): read from
    ``data`` or ``filename``, an ``mi.TensorXf``, differentiable."""

    name, kind, default, positive, differentiable = "data", "tensor", None, False, True
    type = mi.TensorXf

    def read(self, props, plugin):
        given = [k for k in ("data", "filename") if k in props]
        if len(given) != 1:
            fail(plugin, "data", "or 'filename' must be given, exactly one of them (got "
                 f"{' and '.join(given) if given else 'neither'})")
        if given[0] == "filename":
            return grid.load(plugin, str(props["filename"]))
        return grid.as_array(plugin, props["data"])


class SDFGrid(SDFShape):
    __doc__ = __doc__
    PARAMS = (GridData(),)

    def __init__(self, props):
        # Its own family in the broad phase (mitsdf.shapes.shape_table): a grid's values are one
        # array, not stacked with another grid's.
        self._uid = next(_uids)
        super().__init__(props)

    def _values(self):
        data = self.params["data"]
        values = {"data": grid.as_array(self.plugin, data)}
        for name, value in self.params.items():
            if name != "data":
                values[name] = scalars(value)
        return values

    def core(self, values, distortion, modifiers):
        arr = values["data"]
        res = grid.resolution(arr)
        if res not in _fields:
            _fields[res] = grid.field(res)
        lp, ln = grid.lipschitz(arr, by_sign=True)
        # The values as one NumPy array (kernel_data.opaque_values: an aligned mi.Float).
        spec = [("data", mi.Float, np.ascontiguousarray(arr.ravel(), np.float32)),
                ("grid_inv_lipschitz", mi.Vector3f, [1.0 / lp, 1.0 / ln, 0.0])]
        return Core(key=(type(self), res, self._uid), distance=_fields[res], spec=spec,
                    bounds=("box", [0.0] * 3, [1.0] * 3), lipschitz=1.0, uv=grid.uv)

    def _sources(self):
        # The kernel reads the flat values: the tensor's array (the same AD variable).
        out = dict(self.params)
        out["data"] = self.params["data"].array
        return out

    def to_string(self):
        arr = self._applied["data"]
        return (f"SDFGrid[resolution (x, y, z)={grid.resolution(arr)}, "
                f"lipschitz={grid.lipschitz(arr):.4g}, center={self._applied['center']}]")


mi.register_shape("sdf_grid", SDFGrid)
