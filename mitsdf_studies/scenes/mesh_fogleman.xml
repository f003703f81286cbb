<?xml version="1.0"?>
<!-- fogleman/sdf's README example in mitsdf: sphere(1) & box(1.5) minus cylinders of radius
     0.5 along x, y and z (sdf's cylinders are infinite; these are capped at |y| = 2, outside
     the sphere). Meshed by mitsdf_studies/mesh_bench.py; no camera, no integrator. -->
<scene version="3.0.0">
    <shape type="sdf_difference" id="example">
        <shape type="sdf_intersection">
            <shape type="sdf_sphere"><float name="radius" value="1"/></shape>
            <shape type="sdf_box"><vector name="half_extents" value="0.75, 0.75, 0.75"/></shape>
        </shape>
        <shape type="sdf_cylinder">
            <float name="radius" value="0.5"/><float name="half_height" value="2"/>
            <transform name="to_world"><rotate z="1" angle="90"/></transform>
        </shape>
        <shape type="sdf_cylinder">
            <float name="radius" value="0.5"/><float name="half_height" value="2"/>
        </shape>
        <shape type="sdf_cylinder">
            <float name="radius" value="0.5"/><float name="half_height" value="2"/>
            <transform name="to_world"><rotate x="1" angle="90"/></transform>
        </shape>
    </shape>
</scene>
