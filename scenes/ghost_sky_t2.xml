<?xml version="1.0"?>
<!-- The ghost sky at time 2: clouds up, smaller eyes. -->
<scene version="3.0.0">
    <default name="width" value="640"/>
    <default name="height" value="360"/>
    <default name="spp" value="4"/>
    <default name="time" value="2"/>
    <default name="shadows" value="soft"/>
    <default name="shadow_k" value="8"/>
    <default name="fog_density" value="0"/>
    <default name="look_y" value="0.2"/>
    <include filename="include/stage.xml"/>
    <shape type="sdf_sphere" id="sphere">
        <point name="center" value="-1.9, -0.5, 0"/>
        <float name="radius" value="0.6"/>
        <float name="distort_alpha" value="17"/>
        <float name="distort_beta" value="0.05"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.75, 0.25, 0.2"/><rgb name="specular_reflectance" value="0.2"/><float name="exponent" value="40"/></bsdf>
    </shape>
    <emitter type="ghost_sky">
        <float name="scale" value="0.4"/>
        <transform name="to_world"><rotate x="1" angle="8"/></transform>
    </emitter>
</scene>
