"""mitsdf's studies, installed beside ``mitsdf`` by the same distribution but not part of it:
the speed/accuracy benchmark (``mitsdf bench``, ``bench``), the extremes study (``python -m
mitsdf_studies.extremes``), the float64 references the tests and studies share
(``reference``), the NumPy-ray bridge to mitsdf (``rays``) and the NumPy peer tracer
(``numpy_peer``). The scenes they render ship in ``scenes/``; outputs go where they are told.
``mitsdf`` itself never imports this package (only the cli's ``bench`` command, lazily).
"""
