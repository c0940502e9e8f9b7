"""Named indices of refraction, for ``int_ior`` and ``ext_ior`` in scene files.

One table serves the native scene format (``torchrt/scene/specs.py``) and the Mitsuba XML importer
(``torchrt/scene/mitsuba/``). The values are Mitsuba 3's (its ``ior_data`` table in ``mitsuba/render/ior.h``;
most from Hecht, *Optics*, 4th ed., measured between 0 and 20 °C at about 589 nm). ``glass`` is torchrt's own
name for BK7; Mitsuba 3 does not know it, so the importer rejects it like any other unknown name.

Example:
    >>> IOR["bk7"], IOR["water"], IOR["glass"] == IOR["bk7"]
    (1.5046, 1.333, True)
    >>> "glass" in MITSUBA_IOR_NAMES, "acetone" in MITSUBA_IOR_NAMES
    (False, True)
"""

from __future__ import annotations

__all__ = ["IOR", "MITSUBA_IOR_NAMES"]

#: Every name accepted for an index of refraction, with its value.
IOR: dict[str, float] = {
    "vacuum": 1.0,
    "helium": 1.000036,
    "hydrogen": 1.000132,
    "air": 1.000277,
    "carbon dioxide": 1.00045,
    "water": 1.3330,
    "acetone": 1.36,
    "ethanol": 1.361,
    "carbon tetrachloride": 1.461,
    "glycerol": 1.4729,
    "benzene": 1.501,
    "silicone oil": 1.52045,
    "bromine": 1.661,
    "water ice": 1.31,
    "fused quartz": 1.458,
    "pyrex": 1.470,
    "acrylic glass": 1.49,
    "polypropylene": 1.49,
    "bk7": 1.5046,
    "sodium chloride": 1.544,
    "amber": 1.55,
    "pet": 1.5750,
    "diamond": 2.419,
    "glass": 1.5046,
}

#: The names of :data:`IOR` that Mitsuba 3 itself accepts (all but torchrt's ``glass``).
MITSUBA_IOR_NAMES: frozenset[str] = frozenset(IOR) - {"glass"}
