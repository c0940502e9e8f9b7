"""Write scenes/textures/sky.exr, the synthetic HDR sky of the environment-map scene."""

from pathlib import Path

from torchrt.io.exr import write_exr
from torchrt.scene.builtin import synthetic_sky

if __name__ == "__main__":
    out = Path(__file__).resolve().parents[1] / "scenes" / "textures" / "sky.exr"
    write_exr(out, {"color": synthetic_sky()}, metadata={"made_by": "scripts/make_sky.py"})
    print(out)
