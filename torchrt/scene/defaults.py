"""torchrt's render defaults, decided once: what a render uses when neither the call nor the scene says.

The scene loader fills them into ``Scene.render_options`` of a native (JSON/TOML) scene file that
leaves them out, the ``path`` integrator falls back to :data:`DEFAULT_MAX_DEPTH` for a scene
without render options (one built in code), and ``torchrt render`` to :data:`DEFAULT_SPP` for one
without an ``spp`` (a mesh file). A Mitsuba 3 XML file gets Mitsuba's own defaults instead
(:mod:`torchrt.scene.mitsuba.tables`).
"""

from __future__ import annotations

__all__ = ["DEFAULT_MAX_DEPTH", "DEFAULT_SPP"]

#: Samples per pixel. Mitsuba 3's samplers all default to ``sample_count`` 4, and an XML scene
#: renders as Mitsuba renders it; with the same number here, a scene renders the same number of
#: samples whether it is written as XML or JSON, or is a bare mesh file.
DEFAULT_SPP = 4
#: Longest path in segments (Mitsuba 3's semantics). Mitsuba's default is -1 (unbounded); a
#: bound keeps the cost of a sample bounded where Russian roulette alone would let paths in a
#: closed room run long (docs/scene-format.md, "Where torchrt's defaults differ from Mitsuba 3's").
DEFAULT_MAX_DEPTH = 8
