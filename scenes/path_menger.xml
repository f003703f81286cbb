<?xml version="1.0"?>
<!-- Path-traced (sdf_path): an sdf_menger sponge, 3 iterations (a register_sdf shape, mitsdf/shapes/fractals.py), rough plastic on an sdf_plane, under the sky environment map. -->
<scene version="3.0.0">
    <default name="width" value="640"/>
    <default name="height" value="360"/>
    <default name="spp" value="64"/>
    <default name="max_depth" value="6"/>
    <integrator type="sdf_path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world"><lookat origin="1.16, 3.05, -6.67" target="0, 0.95, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="gaussian"/>
        </film>
    </sensor>
    <shape type="sdf_menger" id="sponge">
        <transform name="to_world"><rotate y="1" angle="30"/><translate value="0, 1.0, 0"/></transform>
        <bsdf type="roughplastic">
            <rgb name="diffuse_reflectance" value="0.75, 0.35, 0.2"/>
            <float name="alpha" value="0.15"/>
        </bsdf>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="0"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.35, 0.37, 0.4"/></bsdf>
    </shape>
    <emitter type="envmap">
        <string name="filename" value="textures/sky.exr"/>
        <float name="scale" value="1.2"/>
    </emitter>
</scene>
