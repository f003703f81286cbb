<?xml version="1.0"?>
<!-- Composition: twisted columns, a rounded sdf_box (twist 1.6 rad per unit of height) and a
     cross of two boxes (an sdf_union, twist -1.2), standing on the floor (hard shadows: soft ones show bands on these twisted surfaces). -->
<scene version="3.0.0">
    <default name="width" value="480"/>
    <default name="height" value="270"/>
    <default name="spp" value="16"/>
    <default name="time" value="0"/>
    <default name="shadows" value="hard"/>
    <default name="shadow_k" value="8"/>
    <default name="fog_density" value="0"/>
    <default name="look_y" value="0.2"/>
    <include filename="include/stage.xml"/>
    <shape type="sdf_box" id="column">
        <point name="center" value="-0.9, 0.2, 0"/>
        <vector name="half_extents" value="0.36, 1.15, 0.36"/>
        <float name="round" value="0.05"/>
        <float name="twist" value="1.6"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.8, 0.65, 0.35"/><rgb name="specular_reflectance" value="0.15"/><float name="exponent" value="50"/></bsdf>
    </shape>
    <shape type="sdf_union" id="cross">
        <point name="center" value="0.9, 0.2, 0.3"/>
        <float name="twist" value="-1.2"/>
        <float name="smoothness" value="0.05"/>
        <shape type="sdf_box"><vector name="half_extents" value="0.5, 1.2, 0.14"/></shape>
        <shape type="sdf_box"><vector name="half_extents" value="0.14, 1.2, 0.5"/></shape>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.35, 0.6, 0.75"/><rgb name="specular_reflectance" value="0.15"/><float name="exponent" value="50"/></bsdf>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="-1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.6, 0.6, 0.6"/></bsdf>
    </shape>
</scene>
