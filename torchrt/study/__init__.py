"""The lessons of the talk as functions that measure themselves (docs/lessons.md lists them).

Each ``lesson_*`` renders or samples both sides with the same ray budget, compares against a
converged reference made by torchrt itself (cached on disk as EXR, reproducible from its
seed), and returns a :class:`LessonResult` with the numbers, the talk's figure and whether the
direction agrees. :func:`run_study` runs a selection; ``torchrt study`` prints the table. By
topic, as the talk orders them:

- :mod:`torchrt.study.rays`: choosing rays wisely (L1-L4, L12, L18);
- :mod:`torchrt.study.patterns`: generating sample values carefully (L5-L8, L13);
- :mod:`torchrt.study.budget`: spending the ray budget where it is useful (L9-L11);
- :mod:`torchrt.study.defences`: defending against error (L14-L16);
- L17, the hybrid pipeline, lives with the denoisers (``denoise.study``) and is found through
  the ``torchrt.lessons`` entry point;
- :mod:`torchrt.study.core`: the result row, references and measuring helpers;
  :mod:`torchrt.study.registry`: the lessons by id, running them, the table.
"""

from torchrt.study.core import DEFAULT_CACHE, LessonResult, reference
from torchrt.study.patterns import (
    high_frequency_fraction,
    is_net,
    l2_star_discrepancy,
    pattern_image,
    power_spectrum,
    radial_power_spectrum,
)
from torchrt.study.registry import LESSONS, PLUGIN_GROUP, all_lessons, format_table, run_study, to_json

__all__ = [
    "DEFAULT_CACHE", "LESSONS", "PLUGIN_GROUP", "LessonResult", "all_lessons", "format_table",
    "high_frequency_fraction", "is_net", "l2_star_discrepancy", "pattern_image", "power_spectrum",
    "radial_power_spectrum", "reference", "run_study", "to_json",
]  # fmt: skip
