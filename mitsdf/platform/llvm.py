"""Refuse a variant mitsdf cannot serve, and an LLVM that Dr.Jit's LLVM backend cannot use on
this machine, each with one line that says what to do instead.

The plugins are vectorised Dr.Jit code over Mitsuba's JIT types: the scalar variants (plain
Python floats) cannot run them, and the polarised ones would need Mueller-matrix light and
BSDFs throughout. The GPU variants run the same code and are accepted unchecked.

Dr.Jit loads the newest ``libLLVM`` it finds (or ``DRJIT_LIBLLVM_PATH``). Debian 12 ships
LLVM 14 (which Dr.Jit refuses) and LLVM 15, whose x86 backend aborts the whole process on
the first kernel with ``LLVM ERROR: Cannot select: ... fminimum``. Checking the version at
import turns that abort into a message that names the fix.
"""

MIN_LLVM = 16

FIX = (
    "Install a newer libLLVM (Debian 12: `apt-get install libllvm19`) or point "
    "DRJIT_LIBLLVM_PATH at one, e.g. DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so; "
    "`bash scripts/setup.sh` does the former."
)


SUPPORTED = ("llvm_ad_rgb", "llvm_ad_spectral", "llvm_ad_mono",
             "cuda_ad_rgb", "cuda_ad_spectral", "cuda_ad_mono")


class UnusableLLVM(ImportError):
    pass


class UnsupportedVariant(ImportError):
    pass


def check_variant(variant: str) -> None:
    """Raise UnsupportedVariant, naming the variants mitsdf supports, for any other one, or
    for one this Mitsuba build lacks."""
    import mitsuba as mi

    available = mi.variants()
    if variant in SUPPORTED and variant in available:
        return
    usable = [v for v in SUPPORTED if v in available] or list(SUPPORTED)
    why = "is not supported" if variant not in SUPPORTED else "is not in this Mitsuba build"
    raise UnsupportedVariant(f"mitsdf: Mitsuba variant '{variant}' {why}; mitsdf supports "
                             f"{', '.join(usable)} (call mi.set_variant with one of them first)")


def check_llvm(variant: str) -> None:
    """Raise UnusableLLVM when an ``llvm_*`` variant would run on a broken or missing LLVM."""
    if not variant.startswith("llvm_"):
        return
    import drjit as dr

    try:
        version = tuple(dr.detail.llvm_version())
    except Exception as e:  # Dr.Jit found no usable libLLVM at all
        raise UnusableLLVM(f"mitsdf: Dr.Jit's LLVM backend is unavailable ({e}). {FIX}") from None
    if not version or version[0] < MIN_LLVM:
        found = ".".join(map(str, version)) or "none"
        raise UnusableLLVM(
            f"mitsdf: Dr.Jit loaded LLVM {found}; variant '{variant}' needs LLVM >= {MIN_LLVM} "
            f"(LLVM 15 aborts with 'Cannot select ... fminimum' on the first kernel). {FIX}"
        )
