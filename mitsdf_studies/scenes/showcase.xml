<?xml version="1.0"?>
<!-- The showcase: all five primitives, distortion, soft shadows, fog and the firework sky. -->
<scene version="3.0.0">
    <default name="width" value="640"/>
    <default name="height" value="360"/>
    <default name="spp" value="4"/>
    <default name="time" value="0"/>
    <default name="shadows" value="soft"/>
    <default name="shadow_k" value="8"/>
    <default name="fog_density" value="0.0002"/>
    <default name="look_y" value="0.2"/>
    <include filename="include/stage.xml"/>
    <shape type="sdf_sphere" id="sphere">
        <point name="center" value="0, 0.05, 0.8"/>
        <float name="radius" value="1"/>
        <float name="distort_alpha" value="17"/>
        <float name="distort_beta" value="0.05"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.75, 0.25, 0.2"/><rgb name="specular_reflectance" value="0.2"/><float name="exponent" value="40"/></bsdf>
    </shape>
    <shape type="sdf_ellipsoid" id="ellipsoid">
        <point name="center" value="-2.4, -0.35, 1.4"/>
        <vector name="radii" value="0.9, 0.6, 0.6"/>
        <float name="distort_alpha" value="6"/>
        <float name="distort_beta" value="0.25"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.75, 0.55, 0.12"/><rgb name="specular_reflectance" value="0.2"/><float name="exponent" value="40"/></bsdf>
    </shape>
    <shape type="sdf_box" id="box">
        <transform name="to_world"><rotate y="1" angle="25"/><translate value="2.4, -0.35, 1.4"/></transform>
        <vector name="half_extents" value="0.6, 0.6, 0.6"/>
        <float name="distort_alpha" value="6"/>
        <float name="distort_beta" value="0.1"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.3, 0.7, 0.3"/><rgb name="specular_reflectance" value="0.2"/><float name="exponent" value="40"/></bsdf>
    </shape>
    <shape type="sdf_torus" id="torus">
        <point name="center" value="0, -0.72, -1.5"/>
        <float name="major_radius" value="0.6"/>
        <float name="minor_radius" value="0.24"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.2, 0.55, 0.8"/><rgb name="specular_reflectance" value="0.2"/><float name="exponent" value="40"/></bsdf>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="-1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.55, 0.55, 0.6"/></bsdf>
    </shape>
    <emitter type="firework">
        <float name="scale" value="0.4"/>
        <transform name="to_world"><rotate x="1" angle="8"/></transform>
        <float name="intensity" value="0.9"/>
    </emitter>
</scene>
