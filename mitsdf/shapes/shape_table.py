"""ShapeTable: a scene's SDF shapes grouped into families whose kernel values are gathered by
index, so that the kernel's size depends on the kinds of shape in a scene, not on their count.

A *family* is the set of a scene's shapes that one compiled path can trace: same primitive (the
same distance function), same enabled distortion stages (and distorted axes), same closed form
and parameterisation. Its shapes' record values (parameters, transform, centre, 1/L, distortion
coefficients, bounds) are stacked into arrays of one entry per shape; ``Family.gather(i)``
returns a ``ShapeRecord`` whose values are gathered at the per-lane index ``i``, which every
kernel-layer function (``mitsdf.trace.shape_trace``) traces like a single shape's record.

The stacked values are kept as NumPy arrays and become Dr.Jit arrays afresh at each use:
Dr.Jit orders a kernel's inputs by their creation, so arrays made once, at some render, would
sit elsewhere among the inputs of later renders (whose sampler state is newer) and compile a
second kernel; made at each use, they always sit in the same place.
"""

import weakref
from dataclasses import dataclass, replace

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf.platform import kernel_data
from mitsdf.shapes.shape_record import bounds_of


def family_key(record):
    # The record's key (mitsdf.shapes.model.assemble): everything that decides the
    # field's code, the tree's structure included: the primitive's class and integer
    # parameters (one function per value of a fractal's iterations), the enabled distortion
    # and modifier stages (a repetition's window size), a composite's operator, smoothness and
    # its children's keys, the closed form and the kind of bounds. A family is traced with
    # its first member's functions and each member's values: a composite's values are its
    # children's too, prefixed (mitsdf.shapes.composite), so composites of one structure are one
    # family like any other shapes.
    return (record.kind, record.key)


def _array(kind, data):
    """The Dr.Jit array of stacked NumPy data (one entry per shape, along axis 0)."""
    if kind is mi.Transform4f:
        t = mi.Transform4f()
        t.matrix = mi.Matrix4f(*[[mi.Float(data[:, 0, i, j]) for j in range(4)] for i in range(4)])
        t.inverse_transpose = mi.Matrix4f(*[[mi.Float(data[:, 1, i, j]) for j in range(4)]
                                            for i in range(4)])
        return t
    if kind is mi.Float:
        return mi.Float(data)
    return kind(*[data[:, i] for i in range(3)])


@dataclass
class Family:
    record: object          # a member's record: the functions and flags the family shares
    members: list           # global indices (into ShapeTable.shapes) of its shapes
    params: dict            # name -> (Dr.Jit type, stacked NumPy data)
    values: dict            # name -> (Dr.Jit type, stacked NumPy data)
    whole: frozenset = frozenset()  # params that are one array each, not gathered per lane

    @classmethod
    def of(cls, records, members):
        first = records[0]

        def stack(key):
            return {name: (first.host[name][0], np.stack([r.host[name][1] for r in records]))
                    for name in getattr(first, key)}
        params = stack("params")
        # An array of many values (sdf_grid's) is read whole by its gathers, never per lane:
        # such a shape has a family of its own (its key says so).
        whole = {k for k, (kind, data) in params.items() if kind is mi.Float and data.ndim == 2}
        assert not whole or len(records) == 1, "a family of arrays has one member"
        params = {k: ((kind, data[0]) if k in whole else (kind, data))
                  for k, (kind, data) in params.items()}
        return cls(first, members, params, stack("values"), frozenset(whole))

    def gather(self, index, active=True):
        """The record of shape ``members[index]`` on each lane."""
        g = {k: dr.gather(kind, _array(kind, data), index, active)
             for k, (kind, data) in self.values.items()}
        p = {k: (kernel_data.from_numpy(kind, data) if k in self.whole
                 else dr.gather(kind, _array(kind, data), index, active))
             for k, (kind, data) in self.params.items()}
        bound, shadow = bounds_of(g)
        return replace(self.record, params=p, values=g, bound=bound, shadow_bound=shadow)


class ShapeTable:
    """The SDF shapes of one scene (in the query's order) in families; ``records[i]`` is
    shape i's current record."""

    def __init__(self, shapes):
        # Weak references: a cached table must not keep a deleted scene's shapes alive.
        self._shapes = [weakref.ref(s) for s in shapes]
        self.records = [s.record for s in shapes]
        groups = {}
        for i, r in enumerate(self.records):
            groups.setdefault(family_key(r), []).append(i)
        self.families = [Family.of([self.records[i] for i in m], m) for m in groups.values()]
        self.family_of = np.zeros(len(self.records), np.uint32)   # global index -> family
        self.local_of = np.zeros(len(self.records), np.uint32)    # global index -> member
        for f, family in enumerate(self.families):
            for j, i in enumerate(family.members):
                self.family_of[i], self.local_of[i] = f, j

    def indices(self):
        """(family of, member index within its family) per global index, as Dr.Jit arrays."""
        return mi.UInt32(self.family_of), mi.UInt32(self.local_of)

    def refresh(self):
        """Follow edits (shapes with new records): the global indices of the changed shapes,
        or None where a shape changed family or is gone (a new table is needed)."""
        shapes = [ref() for ref in self._shapes]
        if any(s is None for s in shapes):
            return None
        records = [s.record for s in shapes]
        changed = [i for i, (a, b) in enumerate(zip(self.records, records)) if a is not b]
        if not changed:
            return changed
        if any(family_key(records[i]) != family_key(self.records[i]) for i in changed):
            return None
        self.records = records
        for f in {int(self.family_of[i]) for i in changed}:
            family = self.families[f]
            self.families[f] = Family.of([records[i] for i in family.members], family.members)
        return changed
