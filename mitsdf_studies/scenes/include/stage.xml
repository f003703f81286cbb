<?xml version="1.0"?>
<!-- The gallery's stage: camera looking along +z (where the skies paint their picture), the
     sdf_phong integrator and the sun. Every gallery scene includes it and declares the
     defaults it reads: width, height, spp, time, shadows, shadow_k, fog_density, look_y. -->
<scene version="3.0.0">
    <integrator type="sdf_phong">
        <string name="shadows" value="$shadows"/>
        <float name="shadow_k" value="$shadow_k"/>
        <float name="fog_density" value="$fog_density"/>
        <rgb name="ambient" value="0.08, 0.08, 0.1"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="42"/>
        <float name="shutter_open" value="$time"/>
        <float name="shutter_close" value="$time"/>
        <transform name="to_world">
            <lookat origin="0, 1.7, -6.5" target="0, $look_y, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="box"/>
        </film>
    </sensor>
    <emitter type="directional">
        <vector name="direction" value="-0.5, -1, 0.7"/>
        <rgb name="irradiance" value="2.6, 2.5, 2.3"/>
    </emitter>
</scene>
