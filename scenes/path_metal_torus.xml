<?xml version="1.0"?>
<!-- Path-traced (sdf_path): a rough-gold sdf_torus resting on a checkerboard-textured plinth
     (a native cube: SDF hits have no uv yet), an sdf_plane floor, a sky and a soft panel light. -->
<scene version="3.0.0">
    <default name="width" value="640"/>
    <default name="height" value="360"/>
    <default name="spp" value="64"/>
    <default name="max_depth" value="6"/>
    <integrator type="sdf_path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="48"/>
        <transform name="to_world"><lookat origin="0.5, 2.6, -6.6" target="0, 1.05, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="gaussian"/>
        </film>
    </sensor>
    <shape type="sdf_torus" id="torus">
        <transform name="to_world"><rotate x="1" angle="70"/><rotate y="1" angle="25"/><translate value="0, 1.29, 0"/></transform>
        <float name="major_radius" value="0.7"/>
        <float name="minor_radius" value="0.22"/>
        <bsdf type="roughconductor">
            <string name="material" value="Au"/>
            <float name="alpha" value="0.18"/>
        </bsdf>
    </shape>
    <shape type="cube" id="plinth">
        <transform name="to_world"><scale value="0.9, 0.2, 0.9"/><translate value="0, 0.2, 0"/></transform>
        <bsdf type="roughplastic">
            <float name="alpha" value="0.2"/>
            <texture type="checkerboard" name="diffuse_reflectance">
                <rgb name="color0" value="0.1, 0.1, 0.12"/>
                <rgb name="color1" value="0.8, 0.78, 0.74"/>
                <transform name="to_uv"><scale value="4"/></transform>
            </texture>
        </bsdf>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="0"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.35, 0.4, 0.45"/></bsdf>
    </shape>
    <shape type="rectangle" id="panel">
        <transform name="to_world"><scale value="1.2"/><rotate x="1" angle="60"/><rotate y="1" angle="-35"/><translate value="-2.0, 4.2, -3.5"/></transform>
        <emitter type="area"><rgb name="radiance" value="12, 11.3, 10.5"/></emitter>
    </shape>
    <emitter type="constant"><rgb name="radiance" value="0.25, 0.3, 0.4"/></emitter>
</scene>
