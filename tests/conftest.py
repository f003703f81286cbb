"""Shared fixtures: every test runs on llvm_ad_rgb with the mitsdf plugins registered."""

import numpy as np
import pytest

import mitsuba as mi

mi.set_variant("llvm_ad_rgb")
import mitsdf  # noqa: E402  (registers the plugins for the variant above)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def per_shape(monkeypatch):
    """per_shape(True): the broad phase from one box-bounded shape on; per_shape(False): never
    (every shape traced on its own). The cache of broad phases is cleared either way."""
    from mitsdf.trace import query

    def switch(on):
        monkeypatch.setattr(query, "BROAD_PHASE_MIN", 1 if on else 10 ** 9)
        query._broad_phases.clear()
    yield switch
    query._broad_phases.clear()
