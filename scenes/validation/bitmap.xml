<?xml version="1.0" encoding="utf-8"?>
<!-- Validation scene (scripts/make_references.py): an 8-bit PNG (sRGB-decoded) on diffuse
     reflectance: bilinear on a rectangle, nearest with mirror wrapping and a to_uv scale on a
     sphere; an area light and a constant sky. The texture's white top-left corner shows its
     orientation. -->
<scene version="3.0.0">
    <integrator type="path">
        <integer name="max_depth" value="3"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="45"/>
        <transform name="to_world">
            <lookat origin="0.3, 2.4, 3.4" target="0, 0.3, 0" up="0, 1, 0"/>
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
            <texture type="bitmap" name="reflectance">
                <string name="filename" value="../textures/gradient_grid.png"/>
            </texture>
        </bsdf>
    </shape>
    <shape type="sphere" id="ball">
        <point name="center" value="0.3, 0.5, 0.3"/>
        <float name="radius" value="0.5"/>
        <bsdf type="diffuse">
            <texture type="bitmap" name="reflectance">
                <string name="filename" value="../textures/gradient_grid.png"/>
                <string name="filter_type" value="nearest"/>
                <string name="wrap_mode" value="mirror"/>
                <transform name="to_uv"><scale x="3" y="2"/></transform>
            </texture>
        </bsdf>
    </shape>
    <shape type="rectangle" id="light">
        <transform name="to_world"><scale value="0.6"/><rotate x="1" angle="90"/><translate value="-0.5, 2.2, 0.5"/></transform>
        <emitter type="area"><rgb name="radiance" value="6, 5.5, 5"/></emitter>
    </shape>
    <emitter type="constant"><rgb name="radiance" value="0.4, 0.4, 0.45"/></emitter>
</scene>
