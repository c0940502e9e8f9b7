<?xml version="1.0" encoding="utf-8"?>
<!-- Validation scene (scripts/make_references.py): what Mitsuba 3 does where a scene is silent.
     Rough conductor, rough dielectric and rough plastic spheres without a "distribution" (Mitsuba's
     default: Beckmann), and two emitting shapes without a BSDF (Mitsuba gives them a black diffuse
     one, so they show exactly their radiance), over a diffuse floor and back wall. -->
<scene version="3.0.0">
    <integrator type="path">
        <integer name="max_depth" value="6"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0, 1.2, 4.5" target="0, 0.5, 0" up="0, 1, 0"/>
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
        <transform name="to_world"><scale value="3"/><rotate x="1" angle="-90"/></transform>
        <ref id="grey"/>
    </shape>
    <shape type="rectangle" id="back wall">
        <transform name="to_world"><scale value="3, 2, 1"/><translate value="0, 2, -1.5"/></transform>
        <ref id="grey"/>
    </shape>
    <shape type="sphere" id="gold">
        <point name="center" value="-1.1, 0.45, 0"/>
        <float name="radius" value="0.45"/>
        <bsdf type="roughconductor">
            <string name="material" value="Au"/>
            <float name="alpha" value="0.25"/>
        </bsdf>
    </shape>
    <shape type="sphere" id="frosted glass">
        <point name="center" value="0, 0.45, 0.3"/>
        <float name="radius" value="0.45"/>
        <bsdf type="roughdielectric">
            <float name="alpha" value="0.2"/>
        </bsdf>
    </shape>
    <shape type="sphere" id="plastic">
        <point name="center" value="1.1, 0.45, 0"/>
        <float name="radius" value="0.45"/>
        <bsdf type="roughplastic">
            <rgb name="diffuse_reflectance" value="0.1, 0.3, 0.7"/>
            <float name="alpha" value="0.15"/>
        </bsdf>
    </shape>
    <shape type="sphere" id="warm light">
        <point name="center" value="-0.6, 1.45, 0.6"/>
        <float name="radius" value="0.2"/>
        <emitter type="area"><rgb name="radiance" value="20, 15, 10"/></emitter>
    </shape>
    <shape type="rectangle" id="cool panel">
        <transform name="to_world">
            <scale value="0.35, 0.25, 1"/><translate value="0.9, 1.4, -1.2"/>
        </transform>
        <emitter type="area"><rgb name="radiance" value="6, 9, 14"/></emitter>
    </shape>
</scene>
