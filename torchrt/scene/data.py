"""Where the built-in scene files are: inside the installed package, else the source tree's ``scenes/``.

A wheel carries a copy of ``scenes/`` as ``torchrt/_scenes`` (setup.py's ``build_py`` step puts
it there), because a non-editable ``pip install .`` leaves the source tree behind. An editable
install or a checkout on ``PYTHONPATH`` has no ``torchrt/_scenes`` and reads ``scenes/`` itself.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["PACKAGED_SCENES", "SOURCE_SCENES", "scenes_dir"]

#: The copy of ``scenes/`` inside an installed wheel.
PACKAGED_SCENES = Path(__file__).resolve().parents[1] / "_scenes"
#: ``scenes/`` at the top of a source checkout.
SOURCE_SCENES = Path(__file__).resolve().parents[2] / "scenes"


def scenes_dir(packaged: Path = PACKAGED_SCENES, source: Path = SOURCE_SCENES) -> Path:
    """The folder of the built-in scene files: ``packaged`` when it exists, else ``source``.

    When neither exists the packaged path is returned, so that messages name where an install
    should have put the files.

    Example:
        >>> (scenes_dir() / "cornell_box.json").is_file()
        True
    """
    if packaged.is_dir():
        return packaged
    if source.is_dir():
        return source
    return packaged
