<?xml version="1.0"?>
<!-- The box turned into a pattern in the sky: alpha=6, beta=0.25, remap gamma=0.09, delta=0.05, epsilon=0.15. -->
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
    <shape type="sdf_box" id="box">
        <point name="center" value="0, 0.3, 2"/>
        <vector name="half_extents" value="1, 1, 1"/>
        <float name="distort_alpha" value="6"/>
        <float name="distort_beta" value="0.25"/>
        <float name="remap_gamma" value="0.09"/>
        <float name="remap_delta" value="0.05"/>
        <float name="remap_epsilon" value="0.15"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.8, 0.75, 0.6"/><rgb name="specular_reflectance" value="0.2"/><float name="exponent" value="40"/></bsdf>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="-1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.6, 0.6, 0.6"/></bsdf>
    </shape>
</scene>
