<?xml version="1.0" encoding="utf-8"?>
<!-- Validation scene (scripts/make_references.py): textures on every parameter torchrt lets one
     drive, over every parameterisation. A scene-level checkerboard referenced by the floor; the
     PNG on a rotated cube's plastic (six faces, each mapped onto [0, 1]^2); a disk's rough
     conductor with checkerboard specular_reflectance and alpha (uv = (r, phi / 2 pi)); a sphere
     rotated about x (uv in its own frame); an OBJ strip with vt (flipped, as Mitsuba reads OBJ);
     a rough dielectric sphere with a checkerboard alpha. A point light and a constant sky. -->
<scene version="3.0.0">
    <integrator type="path">
        <integer name="max_depth" value="4"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="50"/>
        <transform name="to_world">
            <lookat origin="0.2, 2.6, 4.2" target="0, 0.5, 0" up="0, 1, 0"/>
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
    <texture type="checkerboard" id="tiles">
        <rgb name="color0" value="0.75, 0.7, 0.65"/>
        <rgb name="color1" value="0.15, 0.2, 0.3"/>
        <transform name="to_uv"><scale x="6" y="6"/></transform>
    </texture>
    <shape type="rectangle" id="floor">
        <transform name="to_world"><scale value="2.5"/><rotate x="1" angle="-90"/></transform>
        <bsdf type="diffuse"><ref name="reflectance" id="tiles"/></bsdf>
    </shape>
    <shape type="cube" id="box">
        <transform name="to_world">
            <scale value="0.35"/><rotate y="1" angle="35"/><rotate x="1" angle="20"/><translate value="-1.0, 0.45, 0.3"/>
        </transform>
        <bsdf type="plastic">
            <texture type="bitmap" name="diffuse_reflectance">
                <string name="filename" value="../textures/gradient_grid.png"/>
            </texture>
        </bsdf>
    </shape>
    <shape type="disk" id="plate">
        <transform name="to_world"><scale value="0.6"/><rotate x="1" angle="-60"/><translate value="0.9, 0.65, -0.4"/></transform>
        <bsdf type="roughconductor">
            <string name="material" value="Au"/>
            <texture type="checkerboard" name="specular_reflectance">
                <rgb name="color0" value="1, 1, 1"/>
                <rgb name="color1" value="0.3, 0.5, 0.9"/>
                <transform name="to_uv"><scale x="3" y="8"/></transform>
            </texture>
            <texture type="checkerboard" name="alpha">
                <rgb name="color0" value="0.05"/>
                <rgb name="color1" value="0.4"/>
                <transform name="to_uv"><scale x="2" y="4"/></transform>
            </texture>
        </bsdf>
    </shape>
    <shape type="sphere" id="ball">
        <transform name="to_world"><rotate x="1" angle="90"/><scale value="0.45"/><translate value="0.05, 0.45, 0.5"/></transform>
        <bsdf type="diffuse">
            <texture type="checkerboard" name="reflectance">
                <transform name="to_uv"><scale x="8" y="4"/></transform>
            </texture>
        </bsdf>
    </shape>
    <shape type="obj" id="strip">
        <string name="filename" value="../meshes/uv_wedge.obj"/>
        <transform name="to_world"><scale value="0.7"/><translate value="0, 0, -1.2"/></transform>
        <bsdf type="twosided">
            <bsdf type="diffuse">
                <texture type="bitmap" name="reflectance">
                    <string name="filename" value="../textures/gradient_grid.png"/>
                    <string name="filter_type" value="nearest"/>
                </texture>
            </bsdf>
        </bsdf>
    </shape>
    <shape type="sphere" id="glass">
        <point name="center" value="-0.1, 0.25, 1.4"/>
        <float name="radius" value="0.25"/>
        <bsdf type="roughdielectric">
            <texture type="checkerboard" name="alpha">
                <rgb name="color0" value="0.02"/>
                <rgb name="color1" value="0.3"/>
                <transform name="to_uv"><scale x="4" y="2"/></transform>
            </texture>
        </bsdf>
    </shape>
    <emitter type="point">
        <point name="position" value="1.2, 3.0, 1.5"/>
        <rgb name="intensity" value="14, 13, 12"/>
    </emitter>
    <emitter type="constant"><rgb name="radiance" value="0.35, 0.38, 0.45"/></emitter>
</scene>
