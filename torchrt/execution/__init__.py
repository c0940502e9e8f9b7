"""Frames, sample passes and evaluation cells as independent units of work, run here or on Ray.

Every sample torchrt takes is a pure function of (pixel, sample index, dimension, seed), so a
render splits into units whose results do not depend on where or in which order they run:

- :func:`render_passes` renders sample ranges of one frame and merges them into exactly the
  image of :func:`torchrt.render`;
- :func:`render_frames` renders the frames of an animation, one unit per frame, writing
  ``frame_0000.exr ...`` as they complete and skipping those already written on a rerun;
- :meth:`Backend.map` runs any ``fn(shared, item)`` over a list of items (evaluation cells,
  parameter grids), optionally keeping each result in a cache directory.

There is no scheduler here. :class:`LocalBackend` (the default) runs the units in this process
and never imports Ray; :class:`RayBackend` hands them to Ray as tasks, on a local cluster it
starts or on a running one (``address=`` or ``RAY_ADDRESS``), with Ray's retries for workers
that die. Ray is an optional dependency: ``pip install 'torchrt[ray]'``.

Example:
    >>> import torchrt
    >>> from torchrt.execution import render_passes
    >>> scene = torchrt.load_scene({"camera": {"type": "perspective", "resolution": [4, 3]},
    ...                             "shapes": [{"type": "sphere"}]})
    >>> out = render_passes(scene, spp=4, passes=2, integrator="ao", progress=False)
    >>> bool((out["color"] == torchrt.render(scene, spp=4, integrator="ao")["color"]).all())
    True
"""

from torchrt.execution.backends import BACKENDS, Backend, LocalBackend, RayBackend, UnitError, get_backend
from torchrt.execution.cache import ResultCache
from torchrt.execution.renders import frame_path, render_frames, render_passes
from torchrt.execution.sequence import REFERENCE_SEED_OFFSET
from torchrt.execution.units import RenderUnit, render_block, render_frame, split_samples

__all__ = [
    "BACKENDS", "REFERENCE_SEED_OFFSET", "Backend", "LocalBackend", "RayBackend", "RenderUnit", "ResultCache",
    "UnitError", "frame_path",
    "get_backend", "render_block", "render_frame", "render_frames", "render_passes", "split_samples",
]  # fmt: skip
