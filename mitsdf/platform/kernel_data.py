"""The values a kernel reads, made in one fixed order.

Dr.Jit orders a kernel's inputs by the creation of the variables it reads and hashes the
kernel with that order: the same values made in another order compile a new kernel. So every
value a mitsdf kernel reads (a shape's parameters, transform, bounds and Lipschitz factor, a
distortion's coefficients, a sky's colours) is made here, from an ordered list, as an opaque
variable: editing a parameter changes values and compiles nothing, and loading the same scene
again compiles nothing either.
"""

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf.platform.scopes import Scope


def opaque_values(spec):
    """``spec``: (name, Dr.Jit type, Python value) triples. Returns name -> opaque value,
    created in the order of ``spec``."""
    out = {}
    for name, kind, value in spec:
        if kind is mi.Transform4f:
            value = mi.Transform4f(value)
            dr.make_opaque(value)
        elif kind is mi.Float and np.ndim(value) == 1:
            # An array of many values (sdf_grid's), which dr.opaque does not take: evaluated
            # from aligned memory, here in the order of spec like the others.
            value = from_numpy(mi.Float, value)
        else:
            value = dr.opaque(kind, value)
        out[name] = value
    return out


def inverse(matrix):
    """The inverse of a 4x4 float64 matrix (a transform), as a NumPy array, by Dr.Jit's scalar
    ``rcp``. Not ``np.linalg.inv``: right after a synchronised Dr.Jit kernel it took 2.9 ms per
    4x4 inverse (10 us idle; ``dr.rcp`` 10 us either way), three of them in each edit of a shape,
    which made a 48^2 gradient render's ``params.update()`` 2.6-4 ms instead of 0.5. The stall
    is OpenBLAS's threads beside Dr.Jit's workers: with OPENBLAS_NUM_THREADS=1 it was gone.
    Callers check invertibility first (``props.check_invertible``): a singular matrix gives
    infinities here, where LAPACK raised."""
    return np.array(dr.rcp(dr.scalar.Matrix4f64(np.asarray(matrix, np.float64))))


def from_numpy(kind, *columns):
    """``kind(*columns)`` from 1-D NumPy arrays (one per component), each copied into memory
    aligned to 64 bytes. Dr.Jit's LLVM backend reads NumPy memory where it lies and compiles
    its loads aligned or not by the address, so the same code made one of two kernels as the
    allocator placed the array (a re-run of the test suite compiled about 400 kernels anew)."""
    out = []
    for c in columns:
        c = np.asarray(c, _DTYPES[dr.type_v(kind)])
        raw = np.empty(c.nbytes + 64, np.uint8)
        skip = -raw.ctypes.data % 64
        copy = raw[skip:skip + c.nbytes].view(c.dtype)
        copy[...] = c.ravel()
        out.append(copy)
    return kind(*out)


# Within ``own_arrays()`` ``host_aligned`` passes everything through: for integrators, whose
# rays are made by Dr.Jit (the sensor's, the shading point's), never NumPy memory. Why: its
# walk of a ray's fields cost about 0.08 ms per ``sdf_phong`` frame (4x4, interleaved), a frame
# whose whole tracing is about 1.5 ms.
own_arrays = Scope()


def host_aligned(value):
    """``value`` (a Dr.Jit array or a Dr.Jit struct such as ``mi.Ray3f``) with each evaluated
    LLVM array whose memory is not aligned to 64 bytes copied into memory that is
    (``from_numpy``); anything else as it is. Gradients are kept (``dr.replace_grad``).

    Why: an array made from NumPy (``mi.Float(a)``; a float64 or strided column is first
    converted into a temporary float32 array) is the NumPy memory itself, and the kernels that
    read it are compiled with loads aligned by its address (``align 32`` or ``align 1``): the
    same query on fresh rays compiled a new kernel on most calls (measured on
    ``mitsdf.ray_intersect`` of 1000 rays made by ``mi.Point3f(o[:, 0], o[:, 1], o[:, 2])``
    from float64 arrays: 9 of 10 calls compiled, 6 columns at 16-byte offsets mod 64). Dr.Jit's
    own allocations are aligned, so only such mapped memory is copied (one host copy per
    component); a ray computed lazily from NumPy arrays reads them in its own kernel, which
    no copy here can reach: evaluate it (``dr.eval``) or make it from ``from_numpy``'s arrays."""
    if own_arrays or dr.flag(dr.JitFlag.FreezingScope) or dr.flag(dr.JitFlag.SymbolicScope):
        return value
    fields = getattr(type(value), "DRJIT_STRUCT", None)
    if fields is not None:
        out = type(value)()
        for name in fields:
            setattr(out, name, host_aligned(getattr(value, name)))
        return out
    if not dr.is_array_v(value) or not dr.is_jit_v(value):
        return value
    if dr.depth_v(value) > 1:
        return type(value)(*[host_aligned(c) for c in value])
    if dr.backend_v(value) != dr.JitBackend.LLVM or value.state != dr.VarState.Evaluated \
            or dr.type_v(value) not in _DTYPES or dr.width(value) == 0:
        return value
    host = np.from_dlpack(dr.detach(value))      # the memory itself, not a copy (LLVM)
    if host.ctypes.data % 64 == 0:
        return value
    copy = from_numpy(type(value), host)
    return dr.replace_grad(copy, value) if dr.grad_enabled(value) else copy


_DTYPES = {dr.VarType.Float32: np.float32, dr.VarType.Float64: np.float64,
           dr.VarType.UInt32: np.uint32, dr.VarType.Int32: np.int32, dr.VarType.Bool: np.bool_}


def gather(kind, values, index, active=True):
    """``dr.gather(kind, kind(values), index, active)``: ``values`` a list of Python values (or
    Mitsuba objects, for a pointer type). A frozen function (``dr.freeze``) cannot record a
    copy of a list from the host: while one is recorded, the lookup is a chain of selects of
    opaque values instead (the zeros skipped), which symbolic loops accept too."""
    if not dr.flag(dr.JitFlag.FreezingScope):
        return dr.gather(kind, kind(values), index, active)
    out = dr.zeros(kind)
    for k, v in enumerate(values):
        if v is not None and not (isinstance(v, int) and v == 0):
            out = dr.select(index == k, dr.opaque(kind, v), out)
    return dr.select(active, out, dr.zeros(kind))


def registry_ids(pointer_type, objects):
    """The Dr.Jit registry ids of Mitsuba objects: one read-back for the whole list, or,
    while a frozen function is recorded (which cannot read an array back), each object's
    pointer literal read in turn."""
    if dr.flag(dr.JitFlag.FreezingScope):
        return [int(dr.reinterpret_array(mi.UInt32, pointer_type(o))[0]) for o in objects]
    return dr.reinterpret_array(mi.UInt32, pointer_type(objects)).numpy().tolist()
