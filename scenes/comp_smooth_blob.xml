<?xml version="1.0"?>
<!-- Composition: a smooth blob (sdf_union, smoothness 0.6) of the seed's distorted sphere
     (alpha 6, beta 0.25) and a rotated box, each child keeping its own colour. -->
<scene version="3.0.0">
    <default name="width" value="480"/>
    <default name="height" value="270"/>
    <default name="spp" value="16"/>
    <default name="time" value="0"/>
    <default name="shadows" value="soft"/>
    <default name="shadow_k" value="8"/>
    <default name="fog_density" value="0"/>
    <default name="look_y" value="0.2"/>
    <include filename="include/stage.xml"/>
    <shape type="sdf_union" id="blob">
        <float name="smoothness" value="0.6"/>
        <shape type="sdf_sphere">
            <point name="center" value="-0.5, 0.05, 0"/>
            <float name="radius" value="0.75"/>
            <float name="distort_alpha" value="6"/>
            <float name="distort_beta" value="0.25"/>
            <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.75, 0.25, 0.2"/><rgb name="specular_reflectance" value="0.15"/><float name="exponent" value="50"/></bsdf>
        </shape>
        <shape type="sdf_box">
            <transform name="to_world"><rotate x="1" angle="20"/><rotate y="1" angle="35"/><translate value="0.8, -0.15, 0.2"/></transform>
            <vector name="half_extents" value="0.5, 0.5, 0.5"/>
            <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.2, 0.5, 0.8"/><rgb name="specular_reflectance" value="0.15"/><float name="exponent" value="50"/></bsdf>
        </shape>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="-1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5, 0.5, 0.5"/></bsdf>
    </shape>
</scene>
