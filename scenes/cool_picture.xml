<?xml version="1.0"?>
<!-- Distortion applied to the shadow-casting geometry too: distorted shapes shadow a distorted floor (the seed's 'cool picture'). -->
<scene version="3.0.0">
    <default name="width" value="640"/>
    <default name="height" value="360"/>
    <default name="spp" value="4"/>
    <default name="time" value="0"/>
    <default name="shadows" value="soft"/>
    <default name="shadow_k" value="6"/>
    <default name="fog_density" value="0"/>
    <default name="look_y" value="0.2"/>
    <include filename="include/stage.xml"/>
    <shape type="sdf_sphere" id="sphere">
        <point name="center" value="-1.2, 0.2, 0.5"/>
        <float name="radius" value="1"/>
        <float name="distort_alpha" value="6"/>
        <float name="distort_beta" value="0.25"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.75, 0.25, 0.2"/><rgb name="specular_reflectance" value="0.2"/><float name="exponent" value="40"/></bsdf>
    </shape>
    <shape type="sdf_torus" id="torus">
        <transform name="to_world"><rotate x="1" angle="-50"/><translate value="1.3, 0, 0.3"/></transform>
        <float name="major_radius" value="0.9"/>
        <float name="minor_radius" value="0.3"/>
        <float name="distort_alpha" value="6"/>
        <float name="distort_beta" value="0.25"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.2, 0.55, 0.8"/><rgb name="specular_reflectance" value="0.2"/><float name="exponent" value="40"/></bsdf>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="-1"/>
        <float name="distort_alpha" value="6"/>
        <float name="distort_beta" value="0.25"/>
        <string name="distort_axes" value="y"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.6, 0.6, 0.6"/></bsdf>
    </shape>
</scene>
