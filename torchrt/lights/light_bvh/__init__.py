"""A light BVH for many-light selection from a shading point, with optional adaptive tree splitting.

Every bounded light is summarised by a :class:`LightBounds` record (a box, a cone of emission
normals of half-angle ``theta_o`` with a spread ``theta_e`` beyond it, a power ``phi``, and
whether it emits on both sides; :mod:`.bounds`). :meth:`LightBVH.build` clusters the lights
into a binary tree with the surface area orientation heuristic (SAOH) of Conty Estevez and
Kulla, level by level with tensor ops (:mod:`.build`).

:meth:`LightBVH.sample` descends the tree once per lane with one remapped uniform, choosing each
child with probability proportional to its importance at the shading point, pbrt-v4's
``LightBounds::Importance`` (:mod:`.importance`); :meth:`LightBVH.pmf` recomputes the
probability of a given light by walking from its leaf to the root. Infinite lights are chosen
apart from the tree, with probability ``n_inf / (n_inf + 1)``; zero-power lights are never
chosen (:mod:`.tree`). :meth:`LightBVH.sample_split` adds the paper's adaptive tree splitting,
one light below each node of a cut chosen by an error measure, and :meth:`LightBVH.split_pmf` the
probability of a light within its slot, which MIS needs when next-event estimation splits
(:mod:`.split`). On the CPU the descent, the pmf and splitting run in the native kernel
(:mod:`.native`); the level-by-level tensor code is the reference and the path elsewhere.
:class:`BVHLightSampler` puts the tree behind the light-sampler interface of
:mod:`torchrt.lights.selection` (:mod:`.sampler`), and :func:`point_contributions` and
:func:`selection_variance` compare selection pmfs without rendering (:mod:`.estimator`).

Every pmf here is a probability (unitless): the chance that the light is the one selected. It
multiplies the light's own solid-angle or area density to give the sample's full density.

References:
    A. Conty Estevez, C. Kulla, "Importance Sampling of Many Lights with Adaptive Tree
    Splitting", Proc. ACM Comput. Graph. Interact. Tech. 1(2) (HPG 2018): light bounds, the
    SAOH, importance, and adaptive tree splitting (eqs. 8-10).
    pbrt-v4, ``BVHLightSampler``, ``BVHLightSampler::EvaluateCost`` and ``buildBVH``
    (``src/pbrt/lightsamplers.h/.cpp``); ``LightBounds``, ``Union`` and ``Importance``
    (``src/pbrt/lights.h/.cpp``); ``DirectionCone`` and ``BoundSubtendedDirections``
    (``src/pbrt/util/vecmath.h``).
"""

from torchrt.lights.light_bvh.bounds import LightBounds
from torchrt.lights.light_bvh.build import DEFAULT_BUCKETS, DEFAULT_DISTANCE_CLAMP, DEFAULT_MAX_DEPTH
from torchrt.lights.light_bvh.estimator import point_contributions, selection_variance
from torchrt.lights.light_bvh.sampler import BVHLightSampler
from torchrt.lights.light_bvh.split import DEFAULT_MAX_SPLIT_LIGHTS, DEFAULT_SPLIT_THRESHOLD
from torchrt.lights.light_bvh.tree import LightBVH

__all__ = [
    "DEFAULT_BUCKETS",
    "DEFAULT_DISTANCE_CLAMP",
    "DEFAULT_MAX_DEPTH",
    "DEFAULT_MAX_SPLIT_LIGHTS",
    "DEFAULT_SPLIT_THRESHOLD",
    "BVHLightSampler",
    "LightBVH",
    "LightBounds",
    "point_contributions",
    "selection_variance",
]
