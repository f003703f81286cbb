<?xml version="1.0"?>
<!-- Cross-check: an sdf_sphere beside Mitsuba's analytic sphere of the same size, lit alike. -->
<scene version="3.0.0">
    <default name="width" value="256"/>
    <default name="height" value="256"/>
    <default name="spp" value="1"/>
    <integrator type="sdf_phong">
        <string name="shadows" value="hard"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="35"/>
        <transform name="to_world">
            <lookat origin="0, 1.2, -7" target="0, 0, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="box"/>
        </film>
    </sensor>
    <emitter type="directional">
        <vector name="direction" value="-0.4, -1, 0.6"/>
        <rgb name="irradiance" value="3"/>
    </emitter>
    <shape type="sdf_sphere" id="sdf">
        <point name="center" value="-1.1, 0, 0"/>
        <float name="radius" value="1"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.7, 0.25, 0.2"/></bsdf>
    </shape>
    <shape type="sphere" id="analytic">
        <point name="center" value="1.1, 0, 0"/>
        <float name="radius" value="1"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.7, 0.25, 0.2"/></bsdf>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="-1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.6"/></bsdf>
    </shape>
</scene>
