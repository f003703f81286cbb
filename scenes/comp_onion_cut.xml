<?xml version="1.0"?>
<!-- Composition: nested onion shells (a sphere with onion 0.05 inside another, a solid core)
     cut open by an sdf_difference with a box, showing the layers; the cut faces take the
     box's pale BSDF (the nearest child's). -->
<scene version="3.0.0">
    <default name="width" value="480"/>
    <default name="height" value="270"/>
    <default name="spp" value="16"/>
    <default name="time" value="0"/>
    <default name="shadows" value="soft"/>
    <default name="shadow_k" value="8"/>
    <default name="fog_density" value="0"/>
    <default name="look_y" value="0"/>
    <include filename="include/stage.xml"/>
    <shape type="sdf_difference" id="onion">
        <transform name="to_world"><rotate y="1" angle="-35"/><translate value="0, 0, 0"/></transform>
        <shape type="sdf_union">
            <shape type="sdf_sphere"><float name="radius" value="0.95"/><float name="onion" value="0.05"/><bsdf type="phong"><rgb name="diffuse_reflectance" value="0.8, 0.7, 0.45"/><rgb name="specular_reflectance" value="0.15"/><float name="exponent" value="50"/></bsdf></shape>
            <shape type="sdf_sphere"><float name="radius" value="0.65"/><float name="onion" value="0.05"/><bsdf type="phong"><rgb name="diffuse_reflectance" value="0.8, 0.35, 0.3"/><rgb name="specular_reflectance" value="0.15"/><float name="exponent" value="50"/></bsdf></shape>
            <shape type="sdf_sphere"><float name="radius" value="0.3"/><bsdf type="phong"><rgb name="diffuse_reflectance" value="0.3, 0.55, 0.8"/><rgb name="specular_reflectance" value="0.15"/><float name="exponent" value="50"/></bsdf></shape>
        </shape>
        <shape type="sdf_box">
            <point name="center" value="0, 1.05, -1.05"/>
            <vector name="half_extents" value="1.2, 1.05, 1.05"/>
            <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.75, 0.72, 0.65"/><rgb name="specular_reflectance" value="0.05"/><float name="exponent" value="10"/></bsdf>
        </shape>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="-1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.6, 0.6, 0.6"/></bsdf>
    </shape>
</scene>
