"""Tracing rays through SDF shapes: the sphere tracer and its settings (``tracer``,
``tracer_props``), shadows (``shadow``) and closed-form penumbras (``penumbras``), closed-form
intersections (``intersections``), the per-shape kernels (``shape_trace``), the broad phase
(``broad_phase``), the scene query every integrator calls (``query``, shaped like Mitsuba's
scene methods), dispatch of BSDFs over shapes (``dispatch``) and the check that an integrator
can see SDF shapes (``integrator_check``). Imports: ``mitsdf.platform``, ``mitsdf.shapes``."""
