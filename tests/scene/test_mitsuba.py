from __future__ import annotations

import math
import re
import warnings
from pathlib import Path

import pytest

import torchrt
from torchrt.scene.mitsuba import MitsubaError, MitsubaWarning, mitsuba_to_dict

DATA = Path(__file__).parent / "data"
CORNELL = DATA / "cornell.xml"


def write(tmp_path: Path, body: str, header: str = '<scene version="3.0.0">', name: str = "scene.xml") -> Path:
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f'<?xml version="1.0"?>\n{header}\n{body}\n</scene>\n')
    return path


def line_of(path: Path, needle: str) -> int:
    for i, line in enumerate(path.read_text().splitlines(), start=1):
        if needle in line:
            return i
    raise AssertionError(f"{needle!r} not in {path}")


def raises_at(path: Path, needle: str, *patterns: str, **defaults: str) -> MitsubaError:
    """Converts ``path`` expecting an error at the line holding ``needle``, naming the file and ``patterns``."""
    line = line_of(path, needle)
    with pytest.raises(MitsubaError, match=rf"line {line}\b") as info:
        mitsuba_to_dict(path, **defaults)
    message = str(info.value)
    assert str(path.resolve()) in message
    for pattern in patterns:
        assert re.search(pattern, message), (pattern, message)
    assert info.value.line == line
    return info.value


# ----------------------------------------------------------------------------------------------
# The Cornell box fixture
# ----------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cornell() -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return mitsuba_to_dict(CORNELL)


def test_cornell_top_level_keys(cornell):
    assert list(cornell) == ["camera", "render", "materials", "shapes", "emitters"]


def test_cornell_camera(cornell):
    assert cornell["camera"] == {
        "type": "perspective",
        "fov": 39.3077,
        "fov_axis": "x",
        "resolution": [256, 256],
        "to_world": [{"lookat": {"origin": [0.0, 1.0, 6.8], "target": [0.0, 1.0, 0.0], "up": [0.0, 1.0, 0.0]}}],
    }


def test_cornell_render_uses_default_spp(cornell):
    assert cornell["render"] == {"integrator": "path", "max_depth": 8, "spp": 16, "sampler": "independent"}


def test_cornell_materials(cornell):
    materials = cornell["materials"]
    assert materials["white"] == {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": [0.725, 0.71, 0.68]}}
    assert materials["red"] == {"type": "diffuse", "reflectance": [0.63, 0.065, 0.05]}
    assert materials["green"] == {"type": "diffuse", "reflectance": 0.3}
    # a top-level bsdf without id gets a generated name
    (anonymous,) = set(materials) - {"white", "red", "green"}
    assert materials[anonymous] == {"type": "dielectric", "int_ior": "water", "ext_ior": 1.0}


def test_cornell_shapes(cornell):
    floor, left, light, cube, sphere, mesh, plain = cornell["shapes"]
    assert floor == {
        "type": "rectangle",
        "name": "floor",
        "to_world": [{"scale": 1.0}, {"rotate": {"axis": [1.0, 0.0, 0.0], "angle": -90.0}}],
        "material": "white",
    }
    assert left["material"] == "red"
    assert left["to_world"] == [{"rotate": {"axis": [0.0, 1.0, 0.0], "angle": 90.0}}, {"translate": [-1.0, 1.0, 0.0]}]
    assert light["to_world"] == [
        {"scale": [0.23, 0.19, 1.0]},
        {"rotate": {"axis": [1.0, 0.0, 0.0], "angle": 90.0}},
        {"translate": [0.0, 1.99, 0.0]},
    ]
    assert light["material"] == "white"
    assert light["emitter"] == {"type": "area", "radiance": [17.0, 12.0, 4.0]}
    assert cube["type"] == "cube" and cube["material"] == "green"
    assert cube["to_world"] == [
        {"scale": [0.3, 0.6, 0.3]},
        {"matrix": [[1.0, 0.0, 0.0, 0.33], [0.0, 1.0, 0.0, 0.6], [0.0, 0.0, 1.0, -0.28], [0.0, 0.0, 0.0, 1.0]]},
    ]
    assert sphere == {
        "type": "sphere",
        "center": [-0.4, 0.3, 0.3],
        "radius": 0.3,
        "material": {"type": "roughconductor", "material": "Au", "alpha": 0.2, "distribution": "ggx"},
    }
    assert mesh == {
        "type": "obj",
        "filename": str((DATA / "meshes" / "tri.obj").resolve()),
        "face_normals": True,
        "to_world": [{"translate": [0.0, 0.5, 0.0]}],
    }
    assert Path(mesh["filename"]).is_file()
    assert "emitter" not in mesh and "material" not in mesh
    assert plain == {
        "type": "sphere",
        "center": [0.0, 0.0, 0.0],
        "radius": 1.0,
        "material": {"type": "diffuse", "reflectance": [0.5, 0.5, 0.5]},
    }


def test_cornell_emitters(cornell):
    assert cornell["emitters"] == [{"type": "constant", "radiance": 0.1}]


def test_cornell_override_by_kwargs():
    scene = mitsuba_to_dict(CORNELL, spp=64, res="128")
    assert scene["render"]["spp"] == 64
    assert scene["camera"]["resolution"] == [128, 128]


def test_accepts_str_path():
    assert mitsuba_to_dict(str(CORNELL))["render"]["spp"] == 16


# ----------------------------------------------------------------------------------------------
# Defaults and substitution
# ----------------------------------------------------------------------------------------------


def test_default_substitution_in_any_attribute(tmp_path):
    path = write(
        tmp_path,
        """<default name="kind" value="sphere"/>
<default name="r" value="2.5"/>
<default name="c" value="0.1, 0.2, 0.3"/>
<default name="name" value="ball"/>
<shape type="$kind" id="${name}_1">
    <float name="radius" value="$r"/>
    <bsdf type="diffuse"><rgb name="reflectance" value="$c"/></bsdf>
</shape>""",
    )
    (shape,) = mitsuba_to_dict(path)["shapes"]
    assert shape["type"] == "sphere" and shape["radius"] == 2.5 and shape["name"] == "ball_1"
    assert shape["material"]["reflectance"] == [0.1, 0.2, 0.3]
    (shape,) = mitsuba_to_dict(path, r="4", c=0.5, kind="sphere")["shapes"]
    assert shape["radius"] == 4.0 and shape["material"]["reflectance"] == [0.5, 0.5, 0.5]


def test_kwargs_define_parameters_without_default(tmp_path):
    path = write(tmp_path, '<integrator type="path"><integer name="max_depth" value="$depth"/></integrator>')
    assert mitsuba_to_dict(path, depth=3)["render"]["max_depth"] == 3
    assert mitsuba_to_dict(path, depth="-1")["render"]["max_depth"] == -1


def test_boolean_kwarg_written_as_mitsuba_boolean(tmp_path):
    path = write(
        tmp_path,
        '<shape type="obj"><string name="filename" value="a.obj"/><boolean name="face_normals" value="$fn"/></shape>',
    )
    assert mitsuba_to_dict(path, fn=True)["shapes"][0]["face_normals"] is True
    assert mitsuba_to_dict(path, fn=False)["shapes"][0]["face_normals"] is False


def test_undefined_parameter_is_an_error(tmp_path):
    path = write(tmp_path, '<sensor type="perspective">\n<float name="fov" value="$fov"/>\n</sensor>')
    error = raises_at(path, "$fov", r"\$fov", r"<float>", "undefined parameter")
    assert error.element == "<float>"


def test_default_must_precede_its_use(tmp_path):
    path = write(
        tmp_path,
        '<integrator type="path">\n<integer name="max_depth" value="$d"/>\n</integrator>'
        '\n<default name="d" value="3"/>',
    )
    raises_at(path, "$d", r"\$d")


def test_unused_kwarg_warns(tmp_path):
    path = write(tmp_path, '<default name="spp" value="4"/>')
    with pytest.warns(MitsubaWarning, match="never used: sppp"):
        mitsuba_to_dict(path, sppp=3)


def test_bad_default_element(tmp_path):
    path = write(tmp_path, '<default name="spp"/>')
    raises_at(path, "<default", "<default", "name=")


# ----------------------------------------------------------------------------------------------
# Filenames, sensors, render settings, emitters, transforms
# ----------------------------------------------------------------------------------------------


def test_relative_filenames_resolve_against_the_xml_folder(tmp_path, monkeypatch):
    path = write(
        tmp_path,
        """<shape type="ply"><string name="filename" value="../meshes/bunny.ply"/></shape>
<shape type="obj"><string name="filename" value="/abs/mesh.obj"/></shape>
<emitter type="envmap">
    <string name="filename" value="sky.exr"/>
    <float name="scale" value="2"/>
    <transform name="to_world"><rotate y="1" angle="90"/></transform>
</emitter>""",
        name="scenes/deep/scene.xml",
    )
    monkeypatch.chdir(tmp_path)
    scene = mitsuba_to_dict(Path("scenes/deep/scene.xml"))
    ply, obj = scene["shapes"]
    assert ply == {
        "type": "ply",
        "filename": str((tmp_path / "scenes" / "meshes" / "bunny.ply").resolve()),
        "face_normals": False,
    }
    assert Path(ply["filename"]).is_absolute()
    assert obj["filename"] == str(Path("/abs/mesh.obj").resolve())
    assert scene["emitters"] == [
        {
            "type": "envmap",
            "filename": str((path.parent / "sky.exr").resolve()),
            "scale": 2.0,
            "to_world": [{"rotate": {"axis": [0.0, 1.0, 0.0], "angle": 90.0}}],
        }
    ]


def test_thinlens_sensor_and_sampler_names(tmp_path):
    path = write(
        tmp_path,
        """<sensor type="thinlens">
    <float name="fov" value="30"/>
    <string name="fov_axis" value="y"/>
    <float name="aperture_radius" value="0.05"/>
    <float name="focus_distance" value="4"/>
    <sampler type="multijitter"><integer name="sample_count" value="9"/><integer name="seed" value="7"/></sampler>
    <film type="hdrfilm"><integer name="width" value="320"/><integer name="height" value="240"/></film>
</sensor>
<integrator type="direct"/>""",
    )
    scene = mitsuba_to_dict(path)
    assert scene["camera"] == {
        "type": "perspective",
        "fov": 30.0,
        "fov_axis": "y",
        "resolution": [320, 240],
        "lens_radius": 0.05,
        "focus_distance": 4.0,
    }
    assert scene["render"] == {"integrator": "direct", "spp": 9, "sampler": "multijitter", "seed": 7}


@pytest.mark.parametrize("sampler", ["independent", "stratified", "multijitter", "ldsampler", "orthogonal"])
def test_sampler_names_are_kept(tmp_path, sampler):
    path = write(tmp_path, f'<sensor type="perspective"><sampler type="{sampler}"/></sensor>')
    assert mitsuba_to_dict(path)["render"]["sampler"] == sampler


@pytest.mark.parametrize(("mitsuba", "native"), [("path", "path"), ("volpath", "path"), ("direct", "direct")])
def test_integrators(tmp_path, mitsuba, native):
    path = write(tmp_path, f'<integrator type="{mitsuba}"><integer name="max_depth" value="5"/></integrator>')
    assert mitsuba_to_dict(path)["render"] == {
        "integrator": native,
        "max_depth": 5,
        "spp": 4,
        "sampler": "independent",
    }


def test_mitsuba_defaults_when_elements_are_missing(tmp_path):
    path = write(tmp_path, '<sensor type="perspective"><float name="fov" value="45"/><film type="hdrfilm"/></sensor>')
    scene = mitsuba_to_dict(path)
    assert scene["render"] == {"integrator": "path", "max_depth": -1, "spp": 4, "sampler": "independent"}
    assert scene["camera"]["resolution"] == [768, 576]
    assert scene["materials"] == {} and scene["shapes"] == [] and scene["emitters"] == []
    assert "camera" not in mitsuba_to_dict(write(tmp_path, "", name="empty.xml"))


def test_focal_length_and_diagonal_fov(tmp_path):
    path = write(tmp_path, '<sensor type="perspective"><string name="focal_length" value="50mm"/></sensor>')
    camera = mitsuba_to_dict(path)["camera"]
    assert camera["fov_axis"] == "x"
    # Mitsuba: a 35 mm equivalent focal length gives the diagonal field of view (the film is 768 x 576)
    diagonal = 2 * math.atan(math.hypot(36, 24) / 100)
    assert camera["fov"] == pytest.approx(math.degrees(2 * math.atan(math.tan(diagonal / 2) * 768 / 960)))
    path = write(
        tmp_path,
        """<sensor type="perspective"><float name="fov" value="60"/><string name="fov_axis" value="diagonal"/>
<film type="hdrfilm"><integer name="width" value="300"/><integer name="height" value="400"/></film></sensor>""",
        name="diag.xml",
    )
    camera = mitsuba_to_dict(path)["camera"]
    assert camera["fov_axis"] == "x"
    assert camera["fov"] == pytest.approx(math.degrees(2 * math.atan(math.tan(math.radians(30)) * 300 / 500)))


@pytest.mark.parametrize(
    ("axis", "width", "height", "native"),
    [("smaller", 400, 300, "y"), ("smaller", 300, 400, "x"), ("larger", 400, 300, "x"), ("larger", 300, 400, "y")],
)
def test_smaller_and_larger_fov_axis(tmp_path, axis, width, height, native):
    path = write(
        tmp_path,
        f"""<sensor type="perspective"><float name="fov" value="50"/><string name="fov_axis" value="{axis}"/>
<film type="hdrfilm"><integer name="width" value="{width}"/>
<integer name="height" value="{height}"/></film></sensor>""",
    )
    camera = mitsuba_to_dict(path)["camera"]
    assert camera["fov"] == 50.0 and camera["fov_axis"] == native


def test_ignored_sensor_properties_warn(tmp_path):
    path = write(
        tmp_path,
        """<sensor type="perspective">
    <float name="fov" value="40"/>
    <float name="near_clip" value="0.01"/>
    <float name="far_clip" value="1000"/>
    <film type="hdrfilm"><string name="pixel_format" value="rgb"/><rfilter type="tent"/></film>
</sensor>""",
    )
    with pytest.warns(MitsubaWarning) as record:
        scene = mitsuba_to_dict(path)
    messages = " ".join(str(w.message) for w in record)
    assert "near_clip" in messages and "far_clip" in messages and "pixel_format" in messages and "rfilter" in messages
    assert f"line {line_of(path, 'near_clip')}" in messages
    assert scene["camera"]["fov"] == 40.0


def test_box_filter_is_accepted_silently(tmp_path):
    """A box reconstruction filter is what torchrt does: no warning (others warn, see above)."""
    path = write(
        tmp_path,
        """<sensor type="perspective">
    <film type="hdrfilm"><integer name="width" value="64"/><integer name="height" value="48"/>
        <rfilter type="box"/></film>
</sensor>""",
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scene = mitsuba_to_dict(path)
    assert scene["camera"]["resolution"] == [64, 48]


def test_box_filter_takes_no_properties(tmp_path):
    path = write(
        tmp_path,
        """<sensor type="perspective"><film type="hdrfilm">
<rfilter type="box"><float name="radius" value="1"/></rfilter></film></sensor>""",
    )
    raises_at(path, "rfilter", r'<rfilter type="box">', "takes no properties")


def test_missing_version_warns(tmp_path):
    path = write(tmp_path, '<shape type="cube"/>', header="<scene>")
    with pytest.warns(MitsubaWarning, match="version"):
        scene = mitsuba_to_dict(path)
    assert scene["shapes"] == [{"type": "cube"}]


def test_point_emitter_position_and_to_world(tmp_path):
    path = write(
        tmp_path,
        """<emitter type="point">
    <point name="position" value="0, 2, 0"/>
    <rgb name="intensity" value="5"/>
</emitter>
<emitter type="point">
    <transform name="to_world"><translate x="1"/><translate value="0, 2, 3"/></transform>
    <spectrum name="intensity" value="3"/>
</emitter>
<emitter type="point">
    <transform name="to_world"><scale value="2"/><rotate z="1" angle="90"/><translate x="1"/></transform>
</emitter>""",
    )
    first, second, third = mitsuba_to_dict(path)["emitters"]
    assert first == {"type": "point", "position": [0.0, 2.0, 0.0], "intensity": [5.0, 5.0, 5.0]}
    assert second == {"type": "point", "position": [1.0, 2.0, 3.0], "intensity": 3.0}
    assert third["position"] == pytest.approx([1.0, 0.0, 0.0])


def test_value_forms_and_transform_ops(tmp_path):
    path = write(
        tmp_path,
        """<shape type="disk">
    <transform name="to_world">
        <lookat origin="1,1,1" target="0,0,0"/>
        <matrix value="1 0 0 0 1 0 0 0 2"/>
        <scale x="2"/>
        <rotate value="0 0 1" angle="45"/>
        <translate value="1,  2 ,3"/>
    </transform>
    <bsdf type="plastic"><spectrum name="diffuse_reflectance" value="0.2"/></bsdf>
</shape>
<shape type="sphere">
    <vector name="center" value="1"/>
    <integer name="radius" value="2"/>
    <bsdf type="roughdielectric" id="glass"><string name="int_ior" value="acrylic glass"/></bsdf>
</shape>
<shape type="rectangle"><bsdf type="roughplastic"><float name="alpha" value="0.3"/></bsdf></shape>
<shape type="rectangle"><bsdf type="conductor"/></shape>
<shape type="rectangle">
    <bsdf type="conductor"><rgb name="eta" value="0.2 0.9 1.1"/><float name="k" value="3"/></bsdf>
</shape>""",
    )
    scene = mitsuba_to_dict(path)
    disk, sphere, rough, mirror, metal = scene["shapes"]
    (lookat, matrix, scale, rotate, translate) = disk["to_world"]
    up = lookat["lookat"]["up"]
    assert lookat["lookat"]["origin"] == [1.0, 1.0, 1.0] and lookat["lookat"]["target"] == [0.0, 0.0, 0.0]
    assert abs(sum(up)) < 1e-9 and math.isclose(sum(u * u for u in up), 1.0)  # perpendicular to (1,1,1), unit
    assert matrix == {
        "matrix": [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 2.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    }
    assert scale == {"scale": [2.0, 1.0, 1.0]}
    assert rotate == {"rotate": {"axis": [0.0, 0.0, 1.0], "angle": 45.0}}
    assert translate == {"translate": [1.0, 2.0, 3.0]}
    assert disk["material"] == {"type": "plastic", "diffuse_reflectance": 0.2, "int_ior": 1.49, "ext_ior": 1.000277}
    assert sphere["center"] == [1.0, 1.0, 1.0] and sphere["radius"] == 2.0
    # a nested bsdf with an id goes into the material table
    assert sphere["material"] == "glass"
    assert scene["materials"]["glass"] == {
        "type": "roughdielectric",
        "int_ior": 1.49,
        "ext_ior": 1.000277,
        "alpha": 0.1,
        "distribution": "beckmann",
    }
    assert rough["material"]["alpha"] == 0.3 and rough["material"]["distribution"] == "beckmann"
    assert mirror["material"] == {"type": "conductor", "material": "none"}
    assert metal["material"] == {"type": "conductor", "eta": [0.2, 0.9, 1.1], "k": 3.0}


def test_twosided_with_a_ref_copies_the_material(tmp_path):
    path = write(
        tmp_path,
        """<bsdf type="diffuse" id="base"><rgb name="reflectance" value="0.1, 0.2, 0.3"/></bsdf>
<bsdf type="twosided" id="both"><ref id="base"/></bsdf>
<shape type="cube"><ref id="both"/></shape>""",
    )
    scene = mitsuba_to_dict(path)
    assert scene["materials"]["both"] == {
        "type": "twosided",
        "bsdf": {"type": "diffuse", "reflectance": [0.1, 0.2, 0.3]},
    }
    assert scene["shapes"][0]["material"] == "both"


# ----------------------------------------------------------------------------------------------
# Errors: file, line, element and the supported list
# ----------------------------------------------------------------------------------------------


def test_unknown_scene_element_medium(tmp_path):
    path = write(tmp_path, '<shape type="cube"/>\n<medium type="homogeneous" id="fog"/>')
    error = raises_at(path, "<medium", r'<medium type="homogeneous" id="fog">', "supported: bsdf, default, emitter")
    assert error.element == '<medium type="homogeneous" id="fog">'
    assert error.filename == str(path.resolve())


def test_include_is_unsupported(tmp_path):
    path = write(tmp_path, '<include filename="other.xml"/>')
    raises_at(path, "<include", "<include>", "supported: ")


def test_texture_inside_bsdf(tmp_path):
    path = write(
        tmp_path,
        """<bsdf type="diffuse" id="wood">
    <texture type="mesh_attribute" name="reflectance">
        <string name="name" value="vertex_color"/>
    </texture>
</bsdf>""",
    )
    where = r'<texture type="mesh_attribute" name="reflectance">'
    raises_at(path, "<texture", where, "supported: bitmap, checkerboard")


def test_medium_inside_shape(tmp_path):
    path = write(tmp_path, '<shape type="sphere">\n    <medium type="homogeneous" name="interior"/>\n</shape>')
    raises_at(path, "<medium", "<medium", r"supported: .*bsdf.*emitter")


def test_unknown_bsdf_type(tmp_path):
    path = write(tmp_path, '<shape type="cube"/>\n<bsdf type="measured" id="m"/>')
    raises_at(
        path,
        "measured",
        r'<bsdf type="measured" id="m">',
        "unsupported bsdf type 'measured'",
        "supported: conductor, dielectric, diffuse, plastic",
    )


def test_unknown_shape_type(tmp_path):
    path = write(tmp_path, '\n\n<shape type="serialized">\n<string name="filename" value="a.serialized"/>\n</shape>')
    raises_at(path, 'serialized"', r'<shape type="serialized">', "supported: cube, disk, obj, ply, rectangle, sphere")


@pytest.mark.parametrize(
    ("body", "needle", "patterns"),
    [
        ('<sensor type="radiancemeter"/>', "radiancemeter", ["supported: orthographic, perspective, thinlens"]),
        ('<integrator type="aov"/>', "aov", ["supported: direct, path, volpath"]),
        ('<emitter type="projector"/>', "projector", ["supported: constant, directional, envmap, point, spot"]),
        ('<emitter type="area"><rgb name="radiance" value="1"/></emitter>', "area", ["supported: constant"]),
        ('<shape type="cube"><emitter type="point"/></shape>', "point", ["supported: area"]),
        ('<sensor type="perspective"><film type="specfilm"/></sensor>', "specfilm", ["supported: hdrfilm"]),
        ('<sensor type="perspective"><sampler type="sobol"/></sensor>', "sobol", ["supported: independent"]),
        ('<shape type="cube">\n<float name="radius" value="1"/></shape>', "radius", ["'radius'", "supported: "]),
        ('<bsdf type="diffuse">\n<rgb name="color" value="1"/></bsdf>', "color", ["supported: reflectance"]),
        ('<shape type="cube">\n<ref id="nothing"/></shape>', "nothing", ["unknown id 'nothing'"]),
        ('<shape type="cube" id="c"/>\n<shape type="cube">\n<ref id="c"/></shape>', "ref", ["must name a <bsdf>"]),
        ('<bsdf type="diffuse" id="a"/>\n<bsdf type="diffuse" id="a"/>', 'id="a"/>\n', ["duplicate id 'a'"]),
        ('<bsdf type="twosided">\n<bsdf type="diffuse"/><bsdf type="diffuse"/></bsdf>', "twosided", ["exactly one"]),
        ('<bsdf type="dielectric">\n<string name="int_ior" value="unobtainium"/></bsdf>', "unobtain", ["bk7"]),
        ('<bsdf type="diffuse">\n<string name="reflectance" value="red"/></bsdf>', "red", ["<rgb> or <spectrum>"]),
        ('<shape type="sphere">\n<float name="radius" value="big"/></shape>', "big", ["not a list of numbers"]),
        ('<shape type="cube">\n<boolean name="flip_normals" value="yes"/></shape>', "yes", ["true or false"]),
        (
            '<sensor type="perspective"><film type="hdrfilm">\n<integer name="width" value="1.5"/></film></sensor>',
            "1.5",
            ["not an integer"],
        ),
        ('<shape type="obj"/>', "obj", ["needs a filename"]),
        (
            '<shape type="cube"><transform name="to_world">\n<skew value="1"/></transform></shape>',
            "skew",
            ["<skew>", "supported: lookat, matrix, rotate, scale, translate"],
        ),
        (
            '<shape type="cube"><transform name="to_world">\n<matrix value="1 2 3"/></transform></shape>',
            "matrix",
            ["expected 16 or 9"],
        ),
        (
            '<shape type="cube"><transform name="to_world">\n<rotate angle="3"/></transform></shape>',
            "rotate",
            ["axis is zero"],
        ),
        (
            '<shape type="cube"><transform name="to_world">\n<translate value="1" w="2"/></transform></shape>',
            "translate",
            ["attribute.*w"],
        ),
        ('<integrator type="path"/>\n<integrator type="path"/>', 'path"/>\n', ["one integrator"]),
        ('<shape type="cube">\n<bsdf type="diffuse"/><ref id="x"/></shape>', '"diffuse"/><ref', ["one bsdf"]),
        ('<shape type="cube">\n<float value="1"/></shape>', "float", ['missing attribute "name"']),
        (
            '<shape type="cube"><float name="a" value="1"/>\n<float name="a" value="1"/></shape>',
            '"a" value="1"/></s',
            ["given twice"],
        ),
    ],
)
def test_unsupported_and_bad_content(tmp_path, body, needle, patterns):
    path = write(tmp_path, body)
    text = path.read_text()
    # the element at fault starts on the line holding the needle (or the line after a "\n" in it)
    line = text[: text.index(needle) + len(needle.split("\n")[0])].count("\n") + 1 + needle.count("\n")
    with pytest.raises(MitsubaError, match=rf"line {line}\b") as info:
        mitsuba_to_dict(path)
    message = str(info.value)
    assert str(path.resolve()) in message
    assert info.value.element and info.value.element in message
    for pattern in patterns:
        assert re.search(pattern, message), (pattern, message)


def test_wavelength_spectrum_is_an_error(tmp_path):
    path = write(
        tmp_path,
        '<bsdf type="diffuse">\n    <spectrum name="reflectance" value="400:0.1, 500:0.5, 600:0.9"/>\n</bsdf>',
    )
    raises_at(path, "400:0.1", "only scalar spectra supported", r'<spectrum name="reflectance">')


def test_malformed_xml(tmp_path):
    path = tmp_path / "broken.xml"
    path.write_text('<scene version="3.0.0">\n<shape type="cube">\n</shap>\n</scene>\n')
    with pytest.raises(MitsubaError, match=r"line 3\b.*malformed XML") as info:
        mitsuba_to_dict(path)
    assert str(path.resolve()) in str(info.value)
    assert info.value.line == 3


def test_wrong_root_and_old_version(tmp_path):
    path = tmp_path / "root.xml"
    path.write_text("<?xml version='1.0'?>\n<shapes/>\n")
    with pytest.raises(MitsubaError, match=r"line 2\b.*<shapes>.*root element"):
        mitsuba_to_dict(path)
    path = write(tmp_path, "", header='<scene version="0.6.0">', name="old.xml")
    raises_at(path, "0.6.0", "<scene>", "versions 2.x and 3.x")


def test_error_is_a_value_error():
    assert issubclass(MitsubaError, ValueError)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        mitsuba_to_dict(tmp_path / "nope.xml")


# ----------------------------------------------------------------------------------------------
# The validation scenes (scripts/make_references.py): torchrt sees what Mitsuba 3 sees
# ----------------------------------------------------------------------------------------------

SCENES = Path(__file__).resolve().parents[2] / "scenes"
VALIDATION = {
    "point_light.xml": ({}, {"point"}, set()),
    "sphere_lights.xml": ({}, set(), {"plastic"}),
    "envmap_materials.xml": ({}, {"envmap"}, {"roughconductor", "dielectric", "roughdielectric"}),
}


@pytest.mark.parametrize("name", sorted(VALIDATION))
def test_validation_scenes_load_without_warnings(name):
    from torchrt.scene.loader import load_scene

    defaults, emitters, materials = VALIDATION[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scene = load_scene(SCENES / "validation" / name, **defaults)
    assert {e.type for e in scene.emitters} == emitters
    assert materials <= {m.type for m in scene.materials}
    assert scene.render_options["sampler"] == "independent"
    if name == "envmap_materials.xml":
        assert Path(scene.emitters[0].params["filename"]) == (SCENES / "textures" / "sky.exr").resolve()
        assert (scene.camera.width, scene.camera.height) == (64, 48)
    if name == "sphere_lights.xml":
        lights = [e for e in scene.shape_emitters if e is not None]
        assert len(lights) == 2 and scene.num_spheres == 3


@pytest.mark.parametrize("name", ["cornell_box.xml", *sorted(VALIDATION)])
def test_primary_rays_hits_and_emitters_match_mitsuba(name):
    """Camera rays, first hits, geometric normals (one-sided sides) and seen emission agree with Mitsuba 3."""
    mi = pytest.importorskip("mitsuba")
    import torch

    from torchrt.scene.loader import load_scene

    mi.set_variant("scalar_rgb")
    path = SCENES / name if name == "cornell_box.xml" else SCENES / "validation" / name
    defaults = {"res": "16"} if name == "cornell_box.xml" else {}
    ms = mi.load_file(str(path), **defaults)
    ts = load_scene(path, **defaults)
    sensor = ms.sensors()[0]
    width, height = (int(v) for v in sensor.film().size())
    assert (ts.camera.width, ts.camera.height) == (width, height)
    gen = torch.Generator().manual_seed(0)
    step = max(1, width * height // 256)
    index = torch.arange(0, width * height, step)
    u = torch.rand(index.shape[0], 2, generator=gen, dtype=torch.float64)
    origins, dirs = ts.camera.generate_rays(index, u)
    it = ts.interaction(origins, dirs, ts.trace(origins, dirs))
    px = (index % width).double() + u[:, 0]
    py = (index // width).double() + u[:, 1]
    for k in range(index.shape[0]):
        ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(px[k] / width, py[k] / height), mi.Point2f(0.5))
        d = torch.tensor(list(ray.d), dtype=torch.float64)
        assert torch.allclose(d, dirs[k].double(), atol=1e-5), (k, d, dirs[k])
        si = ms.ray_intersect(ray)
        assert bool(si.is_valid()) == bool(it.valid[k]), k
        if not it.valid[k]:
            continue
        p = torch.tensor(list(si.p), dtype=torch.float64)
        n = torch.tensor(list(si.n), dtype=torch.float64)
        assert torch.allclose(p, it.p[k].double(), atol=1e-4), (k, p, it.p[k])
        assert float(n @ it.n[k].double()) > 0.9999, (k, n, it.n[k])  # same side is the front
        emitter = ts.shape_emitters[int(it.shape_id[k])]
        seen = torch.tensor(list(si.emitter(ms).eval(si)), dtype=torch.float64) if si.emitter(ms) else torch.zeros(3)
        front = float(n @ d) < 0
        expected = emitter.params["radiance"].double() if emitter is not None and front else torch.zeros(3)
        assert torch.allclose(seen, expected), (k, seen, expected)


REFERENCES = Path(__file__).resolve().parents[1] / "data" / "references"


@pytest.mark.parametrize("name", ["cornell_box", "point_light", "sphere_lights", "envmap_materials"])
def test_references_match_their_scenes(name):
    """tests/data/references/<name>.exr (scripts/make_references.py): mean, variance and header fit the scene."""
    import torch

    from torchrt.io.exr import read_exr, read_exr_metadata
    from torchrt.scene.loader import load_scene

    path = REFERENCES / f"{name}.exr"
    meta = read_exr_metadata(path)
    channels = read_exr(path)
    assert set(channels) == {"color", "variance"}
    defaults = dict(item.split("=") for item in meta["scene_defaults"].split(", ")) if "scene_defaults" in meta else {}
    scene = load_scene(Path(__file__).resolve().parents[2] / meta["scene"], **defaults)
    shape = (1, 3, scene.camera.height, scene.camera.width)
    assert channels["color"].shape == shape and channels["variance"].shape == shape
    assert meta["max_depth"] == scene.render_options["max_depth"]
    assert meta["spp"] >= 1024 and meta["mitsuba_version"].startswith("3.") and meta["variant"].endswith("_rgb")
    assert bool(torch.isfinite(channels["color"]).all()) and bool((channels["color"] >= 0).all())
    assert bool((channels["variance"] >= 0).all())
    # The noise is that of thousands of samples: the typical pixel's relative standard error is small.
    lit = channels["color"] > 0
    relative = channels["variance"][lit].sqrt() / channels["color"][lit]
    assert float(relative.median()) < 0.03


def test_checkerboard_texture_on_diffuse_reflectance(tmp_path):
    body = ('<bsdf type="diffuse" id="floor">\n<texture type="checkerboard" name="reflectance">'
            '<rgb name="color0" value="0.9"/><transform name="to_uv"><scale x="4" y="2"/></transform>'
            '</texture></bsdf>')  # fmt: skip
    path = write(tmp_path, body)
    tex = mitsuba_to_dict(path)["materials"]["floor"]["reflectance"]
    assert tex["type"] == "checkerboard" and tex["color0"] == [0.9, 0.9, 0.9]
    assert tex["to_uv"] == [[4.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0]]
    body = '<bsdf type="roughplastic">\n<texture type="checkerboard" name="alpha"/></bsdf>'
    bad = write(tmp_path, body)
    raises_at(bad, "texture", "<texture", "roughplastic bsdf is not supported; supported: diffuse_reflectance")
    bad = write(tmp_path, '<bsdf type="diffuse">\n<texture type="checkerboard" name="alpha"/></bsdf>')
    raises_at(bad, "texture", "<texture", "not supported; supported: reflectance")


def test_scene_level_textures_by_reference_on_every_textured_parameter(tmp_path):
    body = ('<texture type="checkerboard" id="tiles"><rgb name="color0" value="0.7"/></texture>\n'
            '<bsdf type="plastic" id="p"><ref name="diffuse_reflectance" id="tiles"/></bsdf>\n'
            '<bsdf type="roughconductor" id="c"><ref name="specular_reflectance" id="tiles"/>'
            '<texture type="checkerboard" name="alpha"/></bsdf>\n'
            '<bsdf type="roughdielectric" id="d"><ref name="alpha" id="tiles"/></bsdf>\n'
            '<shape type="obj"><string name="filename" value="m.obj"/>'
            '<boolean name="flip_tex_coords" value="false"/></shape>')  # fmt: skip
    materials = (out := mitsuba_to_dict(write(tmp_path, body)))["materials"]
    assert materials["p"]["diffuse_reflectance"]["color0"] == [0.7, 0.7, 0.7]
    assert materials["c"]["specular_reflectance"]["type"] == "checkerboard"
    assert materials["c"]["alpha"]["type"] == "checkerboard" and materials["d"]["alpha"]["type"] == "checkerboard"
    assert out["shapes"][0]["flip_tex_coords"] is False


@pytest.mark.parametrize(("body", "needle", "patterns"), [
    ('<bsdf type="diffuse">\n<ref name="reflectance" id="nowhere"/></bsdf>', "ref", ["unknown id 'nowhere'"]),
    ('<bsdf type="diffuse" id="b"/>\n<bsdf type="diffuse">\n<ref name="reflectance" id="b"/></bsdf>', "ref",
     ["id 'b' is a <bsdf>; a reference here must name a <texture>"]),
    ('<texture type="checkerboard"/>', "texture", ["a texture at the scene level needs an id"]),
    ('<bsdf type="dielectric">\n<texture type="checkerboard" name="int_ior"/></bsdf>', "texture",
     ["unsupported element inside"]),
])  # fmt: skip
def test_bad_texture_references_name_file_line_and_element(tmp_path, body, needle, patterns):
    path = write(tmp_path, body)
    with pytest.raises(MitsubaError) as info:
        mitsuba_to_dict(path)
    message = str(info.value)
    assert str(path.resolve()) in message and f"line {info.value.line}:" in message
    assert info.value.element.startswith("<" + needle) and info.value.element in message
    for pattern in patterns:
        assert re.search(re.escape(pattern), message), (pattern, message)


def test_integrator_rr_depth_and_hide_emitters_are_honoured(tmp_path):
    body = ('<integrator type="path"><integer name="max_depth" value="6"/><integer name="rr_depth" value="3"/>'
            '<boolean name="hide_emitters" value="true"/></integrator>')  # fmt: skip
    render = mitsuba_to_dict(write(tmp_path, body))["render"]
    assert (render["max_depth"], render["rr_depth"], render["hide_emitters"]) == (6, 3, True)
    scene = torchrt.load_scene(write(tmp_path, body + '<emitter type="constant"/>'))
    assert scene.render_options["rr_depth"] == 3 and scene.render_options["hide_emitters"] is True
    with pytest.raises(MitsubaError, match="rr_depth 0 must be >= 1"):
        mitsuba_to_dict(write(tmp_path, '<integrator type="path"><integer name="rr_depth" value="0"/></integrator>'))


def test_nonlinear_plastic_is_refused_and_linear_accepted(tmp_path):
    ok = '<bsdf type="plastic" id="p"><boolean name="nonlinear" value="false"/></bsdf>'
    assert "nonlinear" not in mitsuba_to_dict(write(tmp_path, ok))["materials"]["p"]
    with pytest.raises(MitsubaError, match="nonlinear=true is not supported"):
        mitsuba_to_dict(write(tmp_path, ok.replace("false", "true")))
