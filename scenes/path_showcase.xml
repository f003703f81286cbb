<?xml version="1.0"?>
<!-- The showcase path-traced (sdf_path) under an HDR sky (scenes/textures/sky.exr, made by
     scripts/make_envmap.py): a distorted rough-plastic sphere, a gold ellipsoid, a glass box,
     a rough-metal torus on a grey floor, every one an SDF shape. -->
<scene version="3.0.0">
    <default name="width" value="640"/>
    <default name="height" value="360"/>
    <default name="spp" value="64"/>
    <default name="max_depth" value="6"/>
    <integrator type="sdf_path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="42"/>
        <transform name="to_world"><lookat origin="0, 1.7, -6.5" target="0, 0.2, 0" up="0, 1, 0"/></transform>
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
    <shape type="sdf_sphere" id="sphere">
        <point name="center" value="0, 0.05, 0.8"/>
        <float name="radius" value="1"/>
        <float name="distort_alpha" value="17"/>
        <float name="distort_beta" value="0.05"/>
        <bsdf type="roughplastic"><rgb name="diffuse_reflectance" value="0.75, 0.2, 0.15"/><float name="alpha" value="0.15"/></bsdf>
    </shape>
    <shape type="sdf_ellipsoid" id="ellipsoid">
        <point name="center" value="-2.4, -0.35, 1.4"/>
        <vector name="radii" value="0.9, 0.6, 0.6"/>
        <float name="distort_alpha" value="6"/>
        <float name="distort_beta" value="0.25"/>
        <bsdf type="conductor"><string name="material" value="Au"/></bsdf>
    </shape>
    <shape type="sdf_box" id="box">
        <transform name="to_world"><rotate y="1" angle="25"/><translate value="2.4, -0.35, 1.4"/></transform>
        <vector name="half_extents" value="0.6, 0.6, 0.6"/>
        <bsdf type="dielectric"><float name="int_ior" value="1.5"/></bsdf>
    </shape>
    <shape type="sdf_torus" id="torus">
        <point name="center" value="0, -0.72, -1.5"/>
        <float name="major_radius" value="0.6"/>
        <float name="minor_radius" value="0.24"/>
        <bsdf type="roughconductor"><string name="material" value="Cu"/><float name="alpha" value="0.2"/></bsdf>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="-1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5, 0.5, 0.52"/></bsdf>
    </shape>
</scene>
