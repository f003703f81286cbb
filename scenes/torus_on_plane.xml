<?xml version="1.0"?>
<!-- A torus on a plane with its shadow (seed gallery). -->
<scene version="3.0.0">
    <default name="width" value="640"/>
    <default name="height" value="360"/>
    <default name="spp" value="4"/>
    <default name="time" value="0"/>
    <default name="shadows" value="soft"/>
    <default name="shadow_k" value="8"/>
    <default name="fog_density" value="0"/>
    <default name="look_y" value="0.2"/>
    <include filename="include/stage.xml"/>
    <shape type="sdf_torus" id="torus">
        <transform name="to_world"><rotate x="1" angle="-60"/><translate value="0, -0.2, 0"/></transform>
        <float name="major_radius" value="0.9"/>
        <float name="minor_radius" value="0.3"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.2, 0.55, 0.8"/><rgb name="specular_reflectance" value="0.2"/><float name="exponent" value="40"/></bsdf>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="-1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.6, 0.6, 0.6"/></bsdf>
    </shape>
</scene>
