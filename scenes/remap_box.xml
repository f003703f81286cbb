<?xml version="1.0"?>
<!-- The box modified with alpha=17, beta=0.05 and remap gamma=0.05, delta=0.01, epsilon=0.25. -->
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
        <point name="center" value="0, 0, 0.5"/>
        <vector name="half_extents" value="0.8, 0.8, 0.8"/>
        <float name="distort_alpha" value="17"/>
        <float name="distort_beta" value="0.05"/>
        <float name="remap_gamma" value="0.05"/>
        <float name="remap_delta" value="0.01"/>
        <float name="remap_epsilon" value="0.25"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.7, 0.45, 0.8"/><rgb name="specular_reflectance" value="0.2"/><float name="exponent" value="40"/></bsdf>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="-1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.6, 0.6, 0.6"/></bsdf>
    </shape>
</scene>
