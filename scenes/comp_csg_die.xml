<?xml version="1.0"?>
<!-- Composition: a CSG die, a rounded sdf_box minus six sdf_sphere pips (sdf_difference,
     smoothness 0.02); the pits take the pips' black, the nearest child's BSDF. -->
<scene version="3.0.0">
    <default name="width" value="480"/>
    <default name="height" value="270"/>
    <default name="spp" value="16"/>
    <default name="time" value="0"/>
    <default name="shadows" value="soft"/>
    <default name="shadow_k" value="8"/>
    <default name="fog_density" value="0"/>
    <default name="look_y" value="-0.1"/>
    <include filename="include/stage.xml"/>
    <shape type="sdf_difference" id="die">
        <float name="smoothness" value="0.02"/>
        <transform name="to_world"><rotate y="1" angle="32"/><translate value="0, -0.2, 0"/></transform>
        <shape type="sdf_box">
            <vector name="half_extents" value="0.68, 0.68, 0.68"/>
            <float name="round" value="0.12"/>
            <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.82, 0.8, 0.75"/><rgb name="specular_reflectance" value="0.15"/><float name="exponent" value="50"/></bsdf>
        </shape>
        <shape type="sdf_sphere"><point name="center" value="0, 0, -0.86"/><float name="radius" value="0.17"/><bsdf type="diffuse"><rgb name="reflectance" value="0.03, 0.03, 0.04"/></bsdf></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.3, 0.86, -0.3"/><float name="radius" value="0.17"/><bsdf type="diffuse"><rgb name="reflectance" value="0.03, 0.03, 0.04"/></bsdf></shape>
        <shape type="sdf_sphere"><point name="center" value="0.3, 0.86, 0.3"/><float name="radius" value="0.17"/><bsdf type="diffuse"><rgb name="reflectance" value="0.03, 0.03, 0.04"/></bsdf></shape>
        <shape type="sdf_sphere"><point name="center" value="0.86, -0.35, -0.35"/><float name="radius" value="0.17"/><bsdf type="diffuse"><rgb name="reflectance" value="0.03, 0.03, 0.04"/></bsdf></shape>
        <shape type="sdf_sphere"><point name="center" value="0.86, 0, 0"/><float name="radius" value="0.17"/><bsdf type="diffuse"><rgb name="reflectance" value="0.03, 0.03, 0.04"/></bsdf></shape>
        <shape type="sdf_sphere"><point name="center" value="0.86, 0.35, 0.35"/><float name="radius" value="0.17"/><bsdf type="diffuse"><rgb name="reflectance" value="0.03, 0.03, 0.04"/></bsdf></shape>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="-1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.6, 0.6, 0.6"/></bsdf>
    </shape>
</scene>
