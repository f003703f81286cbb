<?xml version="1.0"?>
<!-- Path-traced Cornell box (sdf_path): a distorted glass sdf_sphere refracting the room, a
     diffuse sdf_box behind it, native rectangles for the walls and the ceiling light. -->
<scene version="3.0.0">
    <default name="width" value="400"/>
    <default name="height" value="400"/>
    <default name="spp" value="64"/>
    <default name="max_depth" value="8"/>
    <integrator type="sdf_path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="38"/>
        <transform name="to_world"><lookat origin="0, 1, 3.9" target="0, 0.95, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="gaussian"/>
        </film>
    </sensor>
    <bsdf type="diffuse" id="white"><rgb name="reflectance" value="0.72, 0.71, 0.68"/></bsdf>
    <shape type="rectangle" id="floor">
        <transform name="to_world"><rotate x="1" angle="-90"/></transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle" id="ceiling">
        <transform name="to_world"><rotate x="1" angle="90"/><translate value="0, 2, 0"/></transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle" id="back">
        <transform name="to_world"><translate value="0, 1, -1"/></transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle" id="left">
        <transform name="to_world"><rotate y="1" angle="90"/><translate value="-1, 1, 0"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.63, 0.07, 0.05"/></bsdf>
    </shape>
    <shape type="rectangle" id="right">
        <transform name="to_world"><rotate y="1" angle="-90"/><translate value="1, 1, 0"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.12, 0.45, 0.09"/></bsdf>
    </shape>
    <shape type="rectangle" id="light">
        <transform name="to_world"><scale value="0.3"/><rotate x="1" angle="90"/><translate value="0, 1.99, 0"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0"/></bsdf>
        <emitter type="area"><rgb name="radiance" value="17, 12, 5"/></emitter>
    </shape>
    <shape type="sdf_sphere" id="glass">
        <point name="center" value="0.25, 0.48, 0.25"/>
        <float name="radius" value="0.45"/>
        <float name="distort_alpha" value="7"/>
        <float name="distort_beta" value="0.06"/>
        <bsdf type="dielectric"><float name="int_ior" value="1.5"/></bsdf>
    </shape>
    <shape type="sdf_box" id="block">
        <transform name="to_world"><rotate y="1" angle="-22"/><translate value="-0.42, 0.55, -0.4"/></transform>
        <vector name="half_extents" value="0.28, 0.55, 0.28"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.7, 0.7, 0.66"/></bsdf>
    </shape>
</scene>
