"""Shared fixtures: every test runs on llvm_ad_rgb with the mitsdf plugins registered."""

import numpy as np
import pytest

import mitsuba as mi

mi.set_variant("llvm_ad_rgb")
import mitsdf  # noqa: E402  (registers the plugins for the variant above)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
