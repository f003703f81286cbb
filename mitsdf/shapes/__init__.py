"""What a shape is: the primitives' distance functions (``primitives``), their surface
parameterisations, the seed's domain distortion (``domain``), modifiers, composites and their
hierarchy (``composite``, ``composite_tree``, ``hierarchy``), grids (``grid``), users' own
SDFs (``user_sdf``) and the shipped fractals, bounds, the record a shape's kernels read
(``shape_record``) and the table that stacks records of one structure (``shape_table``), and
the model of a shape that the plugins call (``model``: parameters, checks, the record's
assembly, ``sdf_class``). Imports: ``mitsdf.platform``."""
