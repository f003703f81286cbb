"""Running frames: time expressions (``expressions``), frame plans and output paths
(``plan``), scenes loaded per frame (``frame_scene``, ``scene_file``), the render loop
(``render``, ``animation``) and the Ray cluster (``cluster``). Imports: every room below
(``mesh`` for ``--bake``)."""
