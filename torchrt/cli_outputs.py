"""What ``torchrt render`` writes: the EXR (every channel, with the metadata) and PNG outputs it was asked for.

A finished render is always written: pixels whose value came out NaN or infinite are counted,
reported in one warning and written as 0 (:func:`replace_non_finite`); depth and position keep
``+inf`` where nothing was hit (the channel contract, torchrt/channels.py). torch and the image
writers are imported when a render is written, not when the command line starts.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

__all__ = ["replace_non_finite", "write_outputs"]


def replace_non_finite(out: Any) -> tuple[Any, dict[str, int]]:
    """The render with NaN and inf replaced by 0, and per channel the number of pixels that had any.

    ``depth`` keeps ``+inf`` and ``position`` its non-finite values where nothing was hit (the
    channel contract, torchrt/channels.py); only NaN or ``-inf`` depth counts there.

    Example:
        >>> import torch
        >>> fixed, bad = replace_non_finite({"color": torch.tensor([[[[1.0, float("nan")]]] * 3])})
        >>> fixed["color"][0, :, 0].tolist(), bad
        ([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]], {'color': 1})
    """
    import torch

    from torchrt.channels import RenderOutput

    channels, counts = {}, {}
    miss = torch.isposinf(out["depth"]) if "depth" in out else None
    for name, t in out.items():
        good = torch.isfinite(t)
        if name == "depth":
            good = good | torch.isposinf(t)
        elif name == "position" and miss is not None:
            good = good | miss
        bad_pixels = int((~good).any(dim=1).sum())
        if bad_pixels:
            counts[name] = bad_pixels
        channels[name] = torch.where(good, t, torch.zeros_like(t)) if bad_pixels else t
    return (RenderOutput(channels) if isinstance(out, RenderOutput) else channels), counts


def write_outputs(args: argparse.Namespace, out: Any, meta: dict[str, str | int | float]) -> list[Path]:
    """Write the EXR and PNG outputs the command line asked for (non-finite values as 0); the paths written."""
    from torchrt.io.png import false_color, write_png

    out, bad = replace_non_finite(out)
    if bad:
        pixels = out["color"].shape[2] * out["color"].shape[3]
        what = ", ".join(f"{name} {n}" for name, n in bad.items())
        print(f"torchrt: warning: non-finite values (NaN or inf) in {max(bad.values())} of {pixels} pixels "
              f"({what}); written as 0", file=sys.stderr)  # fmt: skip
        meta = {**meta, "nonfinite_pixels": int(bad.get("color", max(bad.values())))}
    out_path: Path | None = args.output
    color = out["color"]
    written = []
    if out_path and out_path.suffix.lower() == ".exr":
        from torchrt.io.exr import write_exr

        written.append(write_exr(out_path, out, metadata=meta))
    elif out_path:
        written.append(write_png(out_path, color, exposure=args.exposure))
    if args.png:
        if args.png_channel not in out:
            print(f"torchrt: warning: --png-channel {args.png_channel!r}: this render has {', '.join(out)}; "
                  f"no preview written", file=sys.stderr)  # fmt: skip
        elif args.png_channel == "color" or out[args.png_channel].shape[1] == 3:
            written.append(write_png(args.png, out[args.png_channel], exposure=args.exposure))
        elif out[args.png_channel].shape[1] == 1:
            fc = false_color(out[args.png_channel], log=args.png_channel == "variance")
            written.append(write_png(args.png, fc, srgb=False))
        else:  # two channels (motion, moments): the first in false colour
            written.append(write_png(args.png, false_color(out[args.png_channel][:, :1]), srgb=False))
    return written
