<?xml version="1.0" encoding="utf-8"?>
<!-- Validation scene (scripts/make_references.py): an orthographic sensor (its to_world scales the
     sensor to 2.4 x 1.8 world units, then looks at the scene from above and in front) over a
     diffuse floor, cube and sphere under a rectangular area light. -->
<scene version="3.0.0">
    <integrator type="path">
        <integer name="max_depth" value="4"/>
    </integrator>
    <sensor type="orthographic">
        <transform name="to_world">
            <scale x="1.2" y="1.2"/>
            <lookat origin="1.5, 2.5, 3.5" target="0, 0.3, 0" up="0, 1, 0"/>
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
        <bsdf type="diffuse"><rgb name="reflectance" value="0.6, 0.6, 0.6"/></bsdf>
    </shape>
    <shape type="cube" id="cube">
        <transform name="to_world">
            <scale value="0.3"/><rotate y="1" angle="30"/><translate value="-0.5, 0.3, -0.2"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.2, 0.35, 0.7"/></bsdf>
    </shape>
    <shape type="sphere" id="sphere">
        <point name="center" value="0.5, 0.35, 0.3"/>
        <float name="radius" value="0.35"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.75, 0.3, 0.15"/></bsdf>
    </shape>
    <shape type="rectangle" id="light">
        <transform name="to_world">
            <scale value="0.5"/><rotate x="1" angle="90"/><translate value="0, 2, 0"/>
        </transform>
        <emitter type="area"><rgb name="radiance" value="8, 7, 6"/></emitter>
    </shape>
</scene>
