<?xml version="1.0"?>
<!-- Path-traced (sdf_path): a glass sdf_capsule and a glass sdf_cylinder (dielectric, ior
     1.5) on a grey floor under the HDR sky, with a diffuse sdf_cone behind them. -->
<scene version="3.0.0">
    <default name="width" value="480"/>
    <default name="height" value="270"/>
    <default name="spp" value="192"/>
    <default name="max_depth" value="8"/>
    <integrator type="sdf_path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="38"/>
        <transform name="to_world"><lookat origin="0, 2.2, -9" target="0, -0.1, 0.5" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="gaussian"/>
        </film>
    </sensor>
    <emitter type="envmap">
        <string name="filename" value="textures/sky.exr"/>
        <float name="scale" value="1.2"/>
    </emitter>
    <shape type="sdf_capsule" id="capsule">
        <point name="a" value="-1.9, -0.6, 0.2"/>
        <point name="b" value="-0.5, 0.3, -0.3"/>
        <float name="radius" value="0.4"/>
        <bsdf type="dielectric"><float name="int_ior" value="1.5"/></bsdf>
    </shape>
    <shape type="sdf_cylinder" id="cylinder">
        <transform name="to_world"><rotate z="1" angle="12"/><translate value="1.1, -0.08, 0"/></transform>
        <float name="radius" value="0.6"/>
        <float name="half_height" value="0.8"/>
        <bsdf type="dielectric"><float name="int_ior" value="1.5"/></bsdf>
    </shape>
    <shape type="sdf_cone" id="cone">
        <point name="center" value="0.1, -0.3, 2.2"/>
        <float name="half_height" value="0.7"/>
        <float name="radius_bottom" value="0.6"/>
        <float name="radius_top" value="0.15"/>
        <bsdf type="roughplastic"><rgb name="diffuse_reflectance" value="0.75, 0.2, 0.15"/><float name="alpha" value="0.15"/></bsdf>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="-1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.55, 0.55, 0.6"/></bsdf>
    </shape>
</scene>
