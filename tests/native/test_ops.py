"""The shading kernels as torch ops: schemas, fake kernels and tracing under torch.compile."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

import torchrt
from torchrt import native
from torchrt.camera.native import pack_camera
from torchrt.rendering.settings import RenderSettings
from torchrt.rendering.shading import Shader
from torchrt.sampling.native import sampler_tensor

pytestmark = pytest.mark.skipif(not native.available(), reason="no C++ compiler: the tensor path is all there is")

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def shader():
    scene = torchrt.load_scene(ROOT / "scenes" / "cornell_box.xml", res=16)
    return Shader(scene, RenderSettings(spp=4, sampler="sobol", options={"max_depth": 4, "shading": "fused"}))


def _lanes(n: int = 256) -> tuple[torch.Tensor, torch.Tensor]:
    pixel = torch.arange(n, dtype=torch.int64) % 256
    return pixel, torch.arange(n, dtype=torch.int64) // 256


def _path_args(shader):
    pixel, index = _lanes()
    cam = pack_camera(shader.camera)
    smp = sampler_tensor(shader.sampler)
    o, d = torch.ops.torchrt.camera_rays(cam, smp, pixel, index)
    state = shader.context.state
    native_path = state.native
    opts = torch.tensor([4, 5, 0, 0, 0, 0, 0, 64, *shader.context.forward.tolist(), 4, 8], dtype=torch.float64)
    return native_path, (native_path.handle, smp, opts, o, d, pixel, index)


def test_opcheck_camera_rays(shader):
    pixel, index = _lanes()
    args = (pack_camera(shader.camera), sampler_tensor(shader.sampler), pixel, index)
    torch.library.opcheck(torch.ops.torchrt.camera_rays, args)


def test_opcheck_path_trace(shader):
    _, args = _path_args(shader)
    torch.library.opcheck(torch.ops.torchrt.path_trace, args)


def test_the_ops_trace_whole_under_torch_compile(shader):
    _, (handle, smp, opts, _, _, pixel, index) = _path_args(shader)
    cam = pack_camera(shader.camera)

    def lanes_to_color(pixel, index):
        o, d = torch.ops.torchrt.camera_rays(cam, smp, pixel, index)
        return torch.ops.torchrt.path_trace(handle, smp, opts, o, d, pixel, index)[0].sum(1)

    compiled = torch.compile(lanes_to_color, fullgraph=True, backend="aot_eager")
    torch.testing.assert_close(compiled(pixel, index), lanes_to_color(pixel, index), rtol=0, atol=0)


def test_the_op_refuses_a_dead_handle_and_bad_records(shader):
    _, (handle, smp, opts, o, d, pixel, index) = _path_args(shader)
    with pytest.raises(ValueError, match="no live native scene has handle"):
        torch.ops.torchrt.path_trace(10**9, smp, opts, o, d, pixel, index)
    with pytest.raises(ValueError, match="options must hold 13 numbers"):
        torch.ops.torchrt.path_trace(handle, smp, opts[:5], o, d, pixel, index)
    with pytest.raises(ValueError, match="sampler record"):
        torch.ops.torchrt.path_trace(handle, smp[:3], opts, o, d, pixel, index)
    with pytest.raises(ValueError, match="origin must be"):
        torch.ops.torchrt.path_trace(handle, smp, opts, o.double(), d, pixel, index)
    with pytest.raises(ValueError, match="camera must be"):
        torch.ops.torchrt.camera_rays(torch.zeros(3, dtype=torch.float64), smp, pixel, index)
