<?xml version="1.0" encoding="utf-8"?>
<!-- A Cornell-box-like scene in the supported Mitsuba 3 subset. -->
<scene version="3.0.0">
    <default name="spp" value="16"/>
    <default name="res" value="256"/>

    <integrator type="path">
        <integer name="max_depth" value="8"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="39.3077"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0, 1, 6.8" target="0 1 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$res"/>
            <integer name="height" value="$res"/>
        </film>
    </sensor>

    <bsdf type="twosided" id="white">
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.725, 0.71, 0.68"/>
        </bsdf>
    </bsdf>
    <bsdf type="diffuse" id="red">
        <rgb name="reflectance" value="0.63 0.065 0.05"/>
    </bsdf>
    <bsdf type="diffuse" id="green">
        <spectrum name="reflectance" value="0.3"/>
    </bsdf>
    <bsdf type="dielectric">
        <string name="int_ior" value="water"/>
        <float name="ext_ior" value="1.0"/>
    </bsdf>

    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale value="1"/>
            <rotate x="1" angle="-90"/>
        </transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle" id="left">
        <transform name="to_world">
            <rotate axis="0, 1, 0" angle="90"/>
            <translate x="-1" y="1"/>
        </transform>
        <ref name="bsdf" id="red"/>
    </shape>
    <shape type="rectangle" id="light">
        <transform name="to_world">
            <scale x="0.23" y="0.19" z="1"/>
            <rotate value="1, 0, 0" angle="90"/>
            <translate value="0 1.99 0"/>
        </transform>
        <ref id="white"/>
        <emitter type="area">
            <rgb name="radiance" value="17, 12, 4"/>
        </emitter>
    </shape>
    <shape type="cube">
        <transform name="to_world">
            <scale value="0.3, 0.6, 0.3"/>
            <matrix value="1 0 0 0.33  0 1 0 0.6  0 0 1 -0.28  0 0 0 1"/>
        </transform>
        <ref id="green"/>
    </shape>
    <shape type="sphere">
        <point name="center" x="-0.4" y="0.3" z="0.3"/>
        <float name="radius" value="0.3"/>
        <bsdf type="roughconductor">
            <string name="material" value="Au"/>
            <float name="alpha" value="0.2"/>
            <string name="distribution" value="ggx"/>
        </bsdf>
    </shape>
    <shape type="obj">
        <string name="filename" value="meshes/tri.obj"/>
        <boolean name="face_normals" value="true"/>
        <transform name="to_world">
            <translate value="0, 0.5, 0"/>
        </transform>
    </shape>
    <shape type="sphere">
        <bsdf type="diffuse"/>
    </shape>

    <emitter type="constant">
        <spectrum name="radiance" value="0.1"/>
    </emitter>
</scene>
