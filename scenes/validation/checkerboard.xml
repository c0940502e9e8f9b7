<?xml version="1.0" encoding="utf-8"?>
<!-- Validation scene (scripts/make_references.py): checkerboard textures on diffuse reflectance, on
     a rectangle (uv from its local xy) and a sphere (uv from its spherical angles), with to_uv
     scales, under a rectangular area light and a constant sky. -->
<scene version="3.0.0">
    <integrator type="path">
        <integer name="max_depth" value="4"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="45"/>
        <transform name="to_world">
            <lookat origin="0.4, 2.2, 3.6" target="0, 0.4, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="64"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="64"/>
            <integer name="height" value="48"/>
            <rfilter type="box"/>
        </film>
    </sensor>
    <shape type="rectangle" id="floor">
        <transform name="to_world"><scale value="2"/><rotate x="1" angle="-90"/></transform>
        <bsdf type="diffuse">
            <texture type="checkerboard" name="reflectance">
                <rgb name="color0" value="0.8, 0.75, 0.7"/>
                <rgb name="color1" value="0.1, 0.15, 0.3"/>
                <transform name="to_uv"><scale x="5" y="5"/></transform>
            </texture>
        </bsdf>
    </shape>
    <shape type="sphere" id="ball">
        <point name="center" value="0, 0.5, 0"/>
        <float name="radius" value="0.5"/>
        <bsdf type="diffuse">
            <texture type="checkerboard" name="reflectance">
                <transform name="to_uv"><scale x="8" y="4"/></transform>
            </texture>
        </bsdf>
    </shape>
    <shape type="rectangle" id="light">
        <transform name="to_world"><scale value="0.6"/><rotate x="1" angle="90"/><translate value="-0.5, 2.2, 0.5"/></transform>
        <emitter type="area"><rgb name="radiance" value="6, 5.5, 5"/></emitter>
    </shape>
    <emitter type="constant"><rgb name="radiance" value="0.3, 0.35, 0.45"/></emitter>
</scene>
