"""Numerical stability at the extremes: every case of the extremes study
(mitsdf_studies.extremes.CASES, the table of docs/extremes.md) meets its stated bound (no NaN,
bounded steps, agreement with float64 closed forms or dense references). The bound asserted
here is the bound the report states: they are the same objects."""

import pytest

from mitsdf_studies.extremes import CASES


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test01_case_meets_its_stated_bound(case):
    figures = case.run()
    assert not case.failures(figures), f"{case.name}: {case.failures(figures)}"
