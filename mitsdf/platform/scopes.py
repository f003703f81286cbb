"""Scopes: a switch on while any ``with`` block of it runs on this thread (nested blocks
counted), for a behaviour a caller turns on around the work it wraps (``broad_phase``'s
walks in place, ``kernel_data``'s own arrays)."""

import contextlib
import threading


class Scope:
    """``with scope():`` turns it on for the block; ``bool(scope)`` says whether it is on."""

    def __init__(self):
        self._local = threading.local()

    def __bool__(self):
        return getattr(self._local, "depth", 0) > 0

    @contextlib.contextmanager
    def __call__(self):
        self._local.depth = getattr(self._local, "depth", 0) + 1
        try:
            yield
        finally:
            self._local.depth -= 1
