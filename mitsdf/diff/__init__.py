"""Derivatives beyond the interior ones: the warp (silhouette and shadow-edge derivatives
for ``sdf_path`` and ``sdf_phong``, ``warp``) and the film's derivative (``film_derivative``).
Imports: the rooms below (``platform``, ``shapes``, ``trace``)."""
