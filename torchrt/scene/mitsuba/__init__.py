"""Translate a Mitsuba 3 scene XML file (a documented subset) into torchrt's native scene dict.

``mitsuba_to_dict(path, **defaults)`` reads the file with the standard library's expat (so that
every element keeps its line number) and returns the structure described in
``docs/scene-format.md``: ``camera``, ``render``, ``materials``, ``shapes`` and ``emitters``.
The dict is handed to the native loader, which validates the values (sampler names, metal
names, ...); this package checks the XML's structure and Mitsuba's types.

Mitsuba's semantics are kept where the native format could read a value differently:

- a plugin's Mitsuba defaults are written out, e.g. ``hdrfilm`` is 768 x 576, ``path`` has
  ``max_depth`` -1, the ``independent`` sampler takes 4 samples, rough BSDFs use the
  ``beckmann`` distribution, and a scene without an ``<integrator>`` or ``<sampler>`` gets
  Mitsuba's (``path``, -1, ``independent``, 4);
- transforms stay the list of operations in document order (``[A, B]`` means ``B @ A``);
- ``filename`` values are resolved against the XML file's folder into absolute paths;
- ``$name`` in any attribute is replaced by the value of ``<default name="name" .../>`` or of
  the keyword argument ``name`` (which wins, like ``mitsuba.load_file(path, spp=64)``).

Supported (everything else is a ``MitsubaError`` that names the file, the line, the element and
what is supported there):

- ``<scene version="3.x.x">`` (also 2.x; a missing version warns), ``<default>``;
- ``<sensor type="orthographic">`` (``to_world``, ``near_clip``; ``far_clip`` ignored) and
  ``<sensor type="perspective|thinlens">`` with ``fov``, ``fov_axis`` (``x``, ``y``,
  ``diagonal``, ``smaller``, ``larger``: the last three are converted to ``x``/``y``),
  ``focal_length`` (35 mm equivalent, a diagonal field of view as in Mitsuba), ``to_world``,
  ``aperture_radius``, ``focus_distance``; nested
  ``<film type="hdrfilm">`` (``width``, ``height``; an ``<rfilter type="box"/>`` is torchrt's own
  filter and is accepted silently, other filters warn) and ``<sampler>`` (``independent``,
  ``stratified``, ``multijitter``, ``orthogonal``, ``ldsampler``: ``sample_count``, ``seed``);
- ``<integrator type="path|volpath|direct">`` (``max_depth``, ``rr_depth``, ``hide_emitters``);
- ``<shape type="obj|ply|rectangle|cube|sphere|disk">`` with ``filename``, ``face_normals``,
  ``flip_tex_coords``, ``center``, ``radius``, ``to_world``, a nested or referenced ``<bsdf>``
  and a nested ``<emitter type="area">``;
- ``<bsdf type="diffuse|twosided|conductor|roughconductor|dielectric|roughdielectric|plastic|
  roughplastic">`` (rough ones with ``distribution`` and ``sample_visible``); the parameters of
  ``tables.BSDF_TEXTURED`` (diffuse ``reflectance``, plastic ``diffuse_reflectance``, conductor
  ``specular_reflectance``, the ``alpha`` of rough conductors and dielectrics) also as a nested
  ``<texture type="checkerboard">`` (``color0``, ``color1``, ``to_uv``) or
  ``<texture type="bitmap">`` (``filename``, ``raw``, ``filter_type``, ``wrap_mode``,
  ``to_uv``), or a ``<ref name="..." id="..."/>`` to a ``<texture id="...">`` at the scene level;
- ``<emitter type="point|spot|directional|constant|envmap">`` at the top level, ``area`` inside shapes;
- values ``float``, ``integer``, ``boolean``, ``string``, ``rgb``, scalar ``spectrum``,
  ``point``, ``vector`` and ``transform`` (``lookat``, ``matrix``, ``translate``, ``rotate``,
  ``scale``).

Properties that have no effect on torchrt's image, or that torchrt cannot honour but Mitsuba
scenes carry routinely (``near_clip``, ``pixel_format``, ``samples_per_pass``, ...), are
dropped with a ``MitsubaWarning``.

The package's modules:

- ``parse``: the XML as a tree of elements with line numbers, ``<default>`` and ``$name``;
- ``tables``: the supported plugins and properties, and Mitsuba's defaults;
- ``values``: property values and ``<transform>`` operations;
- ``context``: the state of one conversion, its messages and ids;
- ``sensor``, ``integrator``, ``bsdfs``, ``shapes``, ``emitters``: one converter per kind of element;
- ``convert``: the ``<scene>`` walk and ``mitsuba_to_dict``;
- ``errors``: ``MitsubaError`` and ``MitsubaWarning``.
"""

from torchrt.scene.mitsuba.convert import mitsuba_to_dict
from torchrt.scene.mitsuba.errors import MitsubaError, MitsubaWarning

__all__ = ["MitsubaError", "MitsubaWarning", "mitsuba_to_dict"]
