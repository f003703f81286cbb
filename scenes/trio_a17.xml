<?xml version="1.0"?>
<!-- Sphere, torus and box all distorted with alpha=17, beta=0.05. -->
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
    <shape type="sdf_sphere" id="sphere">
        <point name="center" value="-2.1, 0, 0.5"/>
        <float name="radius" value="1"/>
        <float name="distort_alpha" value="17"/>
        <float name="distort_beta" value="0.05"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.62, 0.62, 0.62"/><rgb name="specular_reflectance" value="0.2"/><float name="exponent" value="40"/></bsdf>
    </shape>
    <shape type="sdf_torus" id="torus">
        <transform name="to_world"><rotate x="1" angle="-60"/><translate value="0, -0.1, 0"/></transform>
        <float name="major_radius" value="0.9"/>
        <float name="minor_radius" value="0.3"/>
        <float name="distort_alpha" value="17"/>
        <float name="distort_beta" value="0.05"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.62, 0.62, 0.62"/><rgb name="specular_reflectance" value="0.2"/><float name="exponent" value="40"/></bsdf>
    </shape>
    <shape type="sdf_box" id="box">
        <transform name="to_world"><rotate y="1" angle="25"/><translate value="2.1, -0.3, 0.5"/></transform>
        <vector name="half_extents" value="0.7, 0.7, 0.7"/>
        <float name="distort_alpha" value="17"/>
        <float name="distort_beta" value="0.05"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.62, 0.62, 0.62"/><rgb name="specular_reflectance" value="0.2"/><float name="exponent" value="40"/></bsdf>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="-1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.6, 0.6, 0.6"/></bsdf>
    </shape>
</scene>
