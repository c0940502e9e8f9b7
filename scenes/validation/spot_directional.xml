<?xml version="1.0" encoding="utf-8"?>
<!-- Validation scene (scripts/make_references.py): a spot light (Mitsuba's default cutoff and beam,
     oriented by a lookat) and a directional light (a sun given by its direction) over a diffuse
     floor, back wall, cube and sphere. Both are delta lights: next-event estimation only. -->
<scene version="3.0.0">
    <integrator type="path">
        <integer name="max_depth" value="4"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="45"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0.3, 1.6, 4.2" target="0, 0.45, 0" up="0, 1, 0"/>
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
    <bsdf type="diffuse" id="grey"><rgb name="reflectance" value="0.6, 0.6, 0.6"/></bsdf>
    <shape type="rectangle" id="floor">
        <transform name="to_world"><scale value="2.5"/><rotate x="1" angle="-90"/></transform>
        <ref id="grey"/>
    </shape>
    <shape type="rectangle" id="back wall">
        <transform name="to_world"><scale value="2.5, 1.5, 1"/><translate value="0, 1.5, -1.5"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.7, 0.65, 0.55"/></bsdf>
    </shape>
    <shape type="cube" id="cube">
        <transform name="to_world">
            <scale value="0.35"/><rotate y="1" angle="25"/><translate value="-0.7, 0.35, -0.2"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.2, 0.35, 0.7"/></bsdf>
    </shape>
    <shape type="sphere" id="sphere">
        <point name="center" value="0.65, 0.4, 0.3"/>
        <float name="radius" value="0.4"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.75, 0.3, 0.15"/></bsdf>
    </shape>
    <emitter type="spot">
        <transform name="to_world">
            <lookat origin="-0.4, 2.4, 1.6" target="0.1, 0.2, -0.1" up="0, 1, 0"/>
        </transform>
        <rgb name="intensity" value="30, 26, 20"/>
    </emitter>
    <emitter type="directional">
        <vector name="direction" value="0.6, -1, -0.4"/>
        <rgb name="irradiance" value="0.6, 0.7, 0.9"/>
    </emitter>
</scene>
