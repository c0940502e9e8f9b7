"""The supported subset of Mitsuba 3's scene format, and Mitsuba's defaults.

Per plugin, a *spec* maps each supported property name to the kind of value it takes (see
``convert_prop`` in ``torchrt/scene/mitsuba/values.py``); the ``*_IGNORED`` tuples name the properties
that are dropped with a ``MitsubaWarning``. The defaults are those of Mitsuba 3's plugin documentation,
written out so that the native loader cannot read a missing value differently.
"""

from __future__ import annotations

import re
from typing import Any

from torchrt.scene.ior import IOR, MITSUBA_IOR_NAMES

# --------------------------------------------------------------------------------------------
# Elements
# --------------------------------------------------------------------------------------------

PROPERTY_TAGS = ("boolean", "float", "integer", "point", "rgb", "spectrum", "string", "transform", "vector")
TRANSFORM_OPS = ("lookat", "matrix", "rotate", "scale", "translate")
SCENE_CHILDREN = ("bsdf", "default", "emitter", "integrator", "sensor", "shape", "texture")

#: Splits a list of numbers written with commas and/or white space.
NUMBER_SPLIT = re.compile(r"[,\s]+")
#: A ``$name`` or ``${name}`` parameter inside an attribute value.
PARAM = re.compile(r"\$(?:\{([A-Za-z_][A-Za-z0-9_]*)\}|([A-Za-z_][A-Za-z0-9_]*))")

# --------------------------------------------------------------------------------------------
# Plugins
# --------------------------------------------------------------------------------------------

SENSORS = ("orthographic", "perspective", "thinlens")
FILMS = ("hdrfilm",)
SAMPLERS = ("independent", "ldsampler", "multijitter", "orthogonal", "stratified")
#: Mitsuba integrator -> torchrt integrator.
INTEGRATORS = {"path": "path", "volpath": "path", "direct": "direct"}
SHAPES = ("cube", "disk", "obj", "ply", "rectangle", "sphere")
BSDFS = (
    "conductor",
    "dielectric",
    "diffuse",
    "plastic",
    "roughconductor",
    "roughdielectric",
    "roughplastic",
    "twosided",
)
TOP_EMITTERS = ("constant", "directional", "envmap", "point", "spot")
FOV_AXES = ("diagonal", "larger", "smaller", "x", "y")

# --------------------------------------------------------------------------------------------
# Named indices of refraction
# --------------------------------------------------------------------------------------------

#: Mitsuba 3's named indices of refraction (a view of ``torchrt/scene/ior.py``).
MITSUBA_IOR: dict[str, float] = {name: value for name, value in IOR.items() if name in MITSUBA_IOR_NAMES}
#: The names written into the scene dict as names, as ``docs/scene-format.md`` spells them; the other
#: names become their numbers.
IOR_KEPT_AS_NAMES = ("air", "bk7", "diamond", "water")

# --------------------------------------------------------------------------------------------
# Properties: name -> expected kind, and the properties dropped with a warning
# --------------------------------------------------------------------------------------------

Spec = dict[str, str]

CAMERA_PROPS: Spec = {"fov": "float", "fov_axis": "str", "focal_length": "str|float", "to_world": "transform"}
THINLENS_PROPS: Spec = {**CAMERA_PROPS, "aperture_radius": "float", "focus_distance": "float"}
ORTHOGRAPHIC_PROPS: Spec = {"to_world": "transform", "near_clip": "float", "far_clip": "float"}
CAMERA_IGNORED = (
    "near_clip",
    "far_clip",
    "shutter_open",
    "shutter_close",
    "principal_point_offset_x",
    "principal_point_offset_y",
)
FILM_PROPS: Spec = {"width": "int", "height": "int"}
FILM_IGNORED = (
    "pixel_format",
    "component_format",
    "crop_offset_x",
    "crop_offset_y",
    "crop_width",
    "crop_height",
    "sample_border",
    "compensate",
    "banner",
    "file_format",
)
SAMPLER_PROPS: Spec = {"sample_count": "int", "seed": "int"}
SAMPLER_IGNORED = ("jitter", "scramble_type")
INTEGRATOR_PROPS: Spec = {"max_depth": "int", "rr_depth": "int", "hide_emitters": "bool"}
INTEGRATOR_IGNORED = ("emitter_samples", "bsdf_samples", "samples_per_pass")

_ROUGH: Spec = {"alpha": "float", "distribution": "str", "sample_visible": "bool"}
_CONDUCTOR: Spec = {"material": "str", "eta": "color", "k": "color", "specular_reflectance": "color"}
_DIELECTRIC: Spec = {"int_ior": "ior", "ext_ior": "ior"}
_PLASTIC: Spec = {"diffuse_reflectance": "color", "int_ior": "ior", "ext_ior": "ior", "nonlinear": "bool"}
BSDF_PROPS: dict[str, Spec] = {
    "diffuse": {"reflectance": "color"},
    "twosided": {},
    "conductor": _CONDUCTOR,
    "roughconductor": {**_CONDUCTOR, **_ROUGH},
    "dielectric": _DIELECTRIC,
    "roughdielectric": {**_DIELECTRIC, **_ROUGH},
    "plastic": _PLASTIC,
    "roughplastic": {**_PLASTIC, **_ROUGH},
}
#: Textures (nested in a BSDF) and their properties.
TEXTURES = ("bitmap", "checkerboard")
TEXTURE_PROPS: dict[str, Spec] = {
    "checkerboard": {"color0": "color", "color1": "color", "to_uv": "transform"},
    "bitmap": {"filename": "filename", "raw": "bool", "filter_type": "str", "wrap_mode": "str", "to_uv": "transform"},
}
#: Per BSDF, the parameters a nested ``<texture>`` (or a ``<ref>`` to one) may drive, as in Mitsuba 3
#: (roughplastic's ``alpha`` is a number there, and so here).
BSDF_TEXTURED: dict[str, tuple[str, ...]] = {
    "diffuse": ("reflectance",),
    "plastic": ("diffuse_reflectance",),
    "roughplastic": ("diffuse_reflectance",),
    "conductor": ("specular_reflectance",),
    "roughconductor": ("specular_reflectance", "alpha"),
    "roughdielectric": ("alpha",),
}
BSDF_IGNORED: dict[str, tuple[str, ...]] = {}

_MESH_PROPS: Spec = {
    "filename": "filename", "face_normals": "bool", "flip_normals": "bool", "flip_tex_coords": "bool",
    "to_world": "transform",
}  # fmt: skip
SHAPE_PROPS: dict[str, Spec] = {
    "obj": _MESH_PROPS,
    "ply": _MESH_PROPS,
    "rectangle": {"flip_normals": "bool", "to_world": "transform"},
    "cube": {"flip_normals": "bool", "to_world": "transform"},
    "disk": {"flip_normals": "bool", "to_world": "transform"},
    "sphere": {"center": "point", "radius": "float", "flip_normals": "bool", "to_world": "transform"},
}
SHAPE_IGNORED: tuple[str, ...] = ()

EMITTER_PROPS: dict[str, Spec] = {
    "area": {"radiance": "color"},
    "point": {"position": "point", "intensity": "color", "to_world": "transform"},
    "spot": {"intensity": "color", "cutoff_angle": "float", "beam_width": "float", "to_world": "transform"},
    "directional": {"irradiance": "color", "direction": "point", "to_world": "transform"},
    "constant": {"radiance": "color"},
    "envmap": {"filename": "filename", "scale": "float", "to_world": "transform"},
}
EMITTER_IGNORED = ("sampling_weight", "mis_compensation")

# --------------------------------------------------------------------------------------------
# Mitsuba 3's defaults
# --------------------------------------------------------------------------------------------

#: ``hdrfilm``'s ``width`` and ``height``.
DEFAULT_RESOLUTION = (768, 576)
#: ``perspective``/``thinlens``: the ``fov_axis``, and the ``focal_length`` used when no ``fov`` is given.
DEFAULT_FOV_AXIS = "x"
DEFAULT_FOCAL_LENGTH = "50mm"
#: A sampler's ``sample_count``.
DEFAULT_SAMPLE_COUNT = 4
#: ``path``'s (and ``volpath``'s) ``max_depth``: unbounded.
DEFAULT_MAX_DEPTH = -1
#: The render settings of a scene without an ``<integrator>``, and of one without a ``<sampler>``.
DEFAULT_INTEGRATOR: dict[str, Any] = {"integrator": "path", "max_depth": DEFAULT_MAX_DEPTH}
DEFAULT_SAMPLER: dict[str, Any] = {"spp": DEFAULT_SAMPLE_COUNT, "sampler": "independent"}

#: Per BSDF; the indices of refraction are Mitsuba's named defaults (``bk7``, ``polypropylene``, ``air``).
BSDF_DEFAULTS: dict[str, dict[str, Any]] = {
    "diffuse": {"reflectance": [0.5, 0.5, 0.5]},
    "roughconductor": {"alpha": 0.1, "distribution": "beckmann"},
    "dielectric": {"int_ior": IOR["bk7"], "ext_ior": IOR["air"]},
    "roughdielectric": {"int_ior": IOR["bk7"], "ext_ior": IOR["air"], "alpha": 0.1, "distribution": "beckmann"},
    "plastic": {"diffuse_reflectance": [0.5, 0.5, 0.5], "int_ior": IOR["polypropylene"], "ext_ior": IOR["air"]},
    "roughplastic": {
        "diffuse_reflectance": [0.5, 0.5, 0.5],
        "int_ior": IOR["polypropylene"],
        "ext_ior": IOR["air"],
        "alpha": 0.1,
        "distribution": "beckmann",
    },
}
#: Per shape type.
SHAPE_DEFAULTS: dict[str, dict[str, Any]] = {
    "sphere": {"center": [0.0, 0.0, 0.0], "radius": 1.0},
    "obj": {"face_normals": False},
    "ply": {"face_normals": False},
}
