<?xml version="1.0" encoding="utf-8"?>
<!-- The Cornell box of cornell_box.json, for Mitsuba 3 (mitsuba.load_file) and torchrt alike. -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="res" value="256"/>
    <integrator type="path">
        <integer name="max_depth" value="8"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="39.3077"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0, 1, 3.86" target="0, 1, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$res"/>
            <integer name="height" value="$res"/>
        </film>
    </sensor>
    <bsdf type="diffuse" id="white"><rgb name="reflectance" value="0.725, 0.71, 0.68"/></bsdf>
    <bsdf type="diffuse" id="red"><rgb name="reflectance" value="0.63, 0.065, 0.05"/></bsdf>
    <bsdf type="diffuse" id="green"><rgb name="reflectance" value="0.14, 0.45, 0.091"/></bsdf>
    <bsdf type="diffuse" id="light_bsdf"><rgb name="reflectance" value="0.78, 0.78, 0.78"/></bsdf>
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
    <shape type="rectangle" id="left wall (red)">
        <transform name="to_world"><rotate y="1" angle="90"/><translate value="-1, 1, 0"/></transform>
        <ref id="red"/>
    </shape>
    <shape type="rectangle" id="right wall (green)">
        <transform name="to_world"><rotate y="1" angle="-90"/><translate value="1, 1, 0"/></transform>
        <ref id="green"/>
    </shape>
    <shape type="cube" id="short block">
        <transform name="to_world">
            <scale value="0.297"/><rotate y="1" angle="-17"/><translate value="-0.33, 0.297, 0.40"/>
        </transform>
        <ref id="white"/>
    </shape>
    <shape type="cube" id="tall block">
        <transform name="to_world">
            <scale value="0.297, 0.594, 0.297"/><rotate y="1" angle="17.5"/><translate value="0.32, 0.594, -0.26"/>
        </transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle" id="light">
        <transform name="to_world">
            <scale value="0.234, 0.188, 1"/><rotate x="1" angle="90"/><translate value="0, 1.98, -0.03"/>
        </transform>
        <ref id="light_bsdf"/>
        <emitter type="area"><rgb name="radiance" value="17, 12, 4"/></emitter>
    </shape>
</scene>
