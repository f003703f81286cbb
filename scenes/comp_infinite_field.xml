<?xml version="1.0"?>
<!-- Composition: an infinite field of rounded boxes (repeat 2.2, 0, 2.2 with no count) on the
     floor, fading into the seed's fog at the horizon under the firework sky. -->
<scene version="3.0.0">
    <default name="width" value="480"/>
    <default name="height" value="270"/>
    <default name="spp" value="16"/>
    <default name="time" value="0"/>
    <default name="shadows" value="soft"/>
    <default name="shadow_k" value="8"/>
    <default name="fog_density" value="0.00002"/>
    <default name="look_y" value="1.2"/>
    <include filename="include/stage.xml"/>
    <shape type="sdf_box" id="field">
        <transform name="to_world"><rotate y="1" angle="20"/><translate value="0, -0.55, 0"/></transform>
        <vector name="half_extents" value="0.32, 0.32, 0.32"/>
        <float name="round" value="0.12"/>
        <vector name="repeat" value="2.2, 0, 2.2"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.75, 0.45, 0.2"/><rgb name="specular_reflectance" value="0.15"/><float name="exponent" value="50"/></bsdf>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="-1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.6, 0.6, 0.6"/></bsdf>
    </shape>
    <emitter type="firework">
        <float name="scale" value="0.4"/>
        <transform name="to_world"><rotate x="1" angle="8"/></transform>
        <float name="intensity" value="0.9"/>
    </emitter>
</scene>
