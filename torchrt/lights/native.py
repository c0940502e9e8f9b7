"""A :class:`~torchrt.lights.lightset.LightSet` in the native library: light sampling and MIS scoring per lane.

:class:`NativeLights` packs a light set once (its lights by kind, the environments with their
sampling distributions, the light selector: uniform, power's alias table, or the light BVH with
its infinite lights and splitting options) into the records of ``csrc/lights.h``, and answers
:meth:`~NativeLights.sample_li`, :meth:`~NativeLights.sample_li_split`,
:meth:`~NativeLights.hit_emission`, :meth:`~NativeLights.escape_emission` and
:meth:`~NativeLights.selection_pmf` with the light set's own signatures and results (within float32
rounding: ``tests/lights/test_native_lights.py``). The same records feed the path tracer's kernel.
"""

from __future__ import annotations

import ctypes

import torch

from torchrt.lights.envmap import ConstantEnvironment, EnvironmentMap
from torchrt.lights.light_bvh.native import tree_record
from torchrt.lights.lightset import LightSet, LightSetSample
from torchrt.native import call, function

__all__ = ["NativeLights", "TrtEnvironment", "TrtLights"]

_P, _I64, _INT = ctypes.c_void_p, ctypes.c_int64, ctypes.c_int
_F3 = ctypes.c_float * 3
_SELECTORS = ("uniform", "power", "bvh")


class TrtEnvironment(ctypes.Structure):
    """``TrtEnvironment`` of ``csrc/lights.h``."""

    _fields_ = [
        ("is_map", ctypes.c_int32), ("height", ctypes.c_int32), ("width", ctypes.c_int32),
        ("has_rotation", ctypes.c_int32), ("radiance", _F3), ("scale", ctypes.c_float),
        ("rotation", ctypes.c_float * 9), ("texels", _P), ("marginal_cdf", _P), ("conditional", _P),
        ("cond_cdf", _P), ("func", _P), ("integral", ctypes.c_double), ("cos_rows", _P), ("dcos", _P),
    ]  # fmt: skip


class _Tree(ctypes.Structure):
    _fields_ = [
        ("feat", _P), ("child", _P), ("parent", _P), ("power_mean", _P), ("power_var", _P), ("num_nodes", _I64),
        ("scale", ctypes.c_double), ("power_scale", ctypes.c_double),
    ]  # fmt: skip


class TrtLights(ctypes.Structure):
    """``TrtLights`` of ``csrc/lights.h``."""

    _fields_ = [
        ("count", _I64), ("kind", _P), ("local", _P), ("offsets", _I64 * 5), ("light_of_prim", _P),
        ("num_prims", _I64), ("tri", _P), ("tri_radiance", _P), ("tri_area", _P), ("sph_center", _P),
        ("sph_radius", _P), ("sph_radiance", _P), ("pt_position", _P), ("pt_intensity", _P), ("pt_axis", _P),
        ("pt_cutoff", _P), ("pt_beam", _P), ("dir_direction", _P), ("dir_irradiance", _P),
        ("environments", _P), ("num_environments", _I64), ("sphere_cone", ctypes.c_int32),
        ("selector", ctypes.c_int32), ("alias_prob", _P), ("alias_index", _P), ("pmf_table", _P), ("tree", _Tree),
        ("leaf_light", _P), ("leaf_of_light", _P), ("infinite", _P), ("num_infinite", _I64),
        ("split_lights", ctypes.c_int32), ("split_threshold", ctypes.c_double),
    ]  # fmt: skip


class NativeLights:
    """The native twin of a :class:`~torchrt.lights.lightset.LightSet` (same light indices and options).

    Args:
        lights: the light set (CPU, float32 lights).

    Raises:
        ValueError: a light set on another device or in another dtype.
    """

    def __init__(self, lights: LightSet) -> None:
        if str(lights.device) != "cpu":
            raise ValueError(f"native lights need a CPU light set, got {lights.device}")
        self.lights = lights
        self._keep: list[object] = []
        rec = TrtLights()
        rec.count = lights.count
        rec.kind, rec.local = self._ptr(lights.kind, torch.int64), self._ptr(lights.local, torch.int64)
        rec.offsets = (_I64 * 5)(*lights.offsets)
        rec.light_of_prim = self._ptr(lights.light_of_prim, torch.int64)
        rec.num_prims = int(lights.light_of_prim.numel())
        rec.tri = self._ptr(lights.tri.reshape(-1, 9))
        rec.tri_radiance = self._ptr(lights.tri_radiance)
        rec.tri_area = self._ptr(lights.triangle_areas())
        rec.sph_center, rec.sph_radius = self._ptr(lights.sph_center), self._ptr(lights.sph_radius)
        rec.sph_radiance = self._ptr(lights.sph_radiance)
        rec.pt_position, rec.pt_intensity = self._ptr(lights.pt_position), self._ptr(lights.pt_intensity)
        rec.pt_axis, rec.pt_cutoff, rec.pt_beam = (self._ptr(t) for t in (lights.pt_axis, lights.pt_cutoff,
                                                                           lights.pt_beam))  # fmt: skip
        rec.dir_direction, rec.dir_irradiance = self._ptr(lights.dir_direction), self._ptr(lights.dir_irradiance)
        envs = [self._environment(e) for e in lights.environments]
        self._envs = (TrtEnvironment * max(len(envs), 1))(*envs)
        rec.environments, rec.num_environments = ctypes.addressof(self._envs), len(envs)
        rec.sphere_cone = int(lights.sphere_sampling == "cone")
        rec.selector = _SELECTORS.index(lights.sampler_name)
        rec.split_lights, rec.split_threshold = lights.split_lights, lights.split_threshold
        sampler = lights.sampler
        if sampler is not None and lights.sampler_name == "power":
            table = sampler.table
            rec.alias_prob = self._ptr(table.prob, torch.float64)
            rec.alias_index = self._ptr(table.alias, torch.int64)
            rec.pmf_table = self._ptr(table.pmf_table, torch.float64)
        if sampler is not None and lights.sampler_name == "bvh":
            bvh = sampler.bvh
            tree, keep = tree_record(bvh)
            self._keep.append(keep)
            rec.tree = _Tree(tree.feat, tree.child, tree.parent, tree.power_mean, tree.power_var, tree.num_nodes,
                             tree.scale, tree.power_scale)  # fmt: skip
            rec.leaf_light = self._ptr(bvh.light, torch.int64)
            rec.leaf_of_light = self._ptr(bvh.leaf_of_light, torch.int64)
            rec.infinite = self._ptr(bvh.infinite_lights, torch.int64)
            rec.num_infinite = int(bvh.infinite_lights.numel())
        self.record = rec

    def _ptr(self, t: torch.Tensor, dtype: torch.dtype = torch.float32) -> int:
        c = t.detach().to(device="cpu", dtype=dtype).contiguous()
        if c.numel() == 0:
            c = torch.zeros(1, dtype=dtype)  # a valid pointer that nothing reads
        self._keep.append(c)
        return c.data_ptr()

    def _environment(self, env: object) -> TrtEnvironment:
        rec = TrtEnvironment()
        if isinstance(env, ConstantEnvironment):
            rec.radiance = _F3(*env.radiance.float().tolist())
            return rec
        assert isinstance(env, EnvironmentMap)
        h, w = env.resolution
        dist = env.distribution
        cos_rows, dcos = env.row_cosines
        rec.is_map, rec.height, rec.width, rec.scale = 1, h, w, float(env.scale)
        if env.rotation is not None:
            rec.has_rotation = 1
            rec.rotation = (ctypes.c_float * 9)(*env.rotation.float().reshape(-1).tolist())
        rec.texels = self._ptr(env.texels)
        rec.marginal_cdf = self._ptr(dist.marginal.cdf, torch.float64)
        rec.conditional = self._ptr(dist.offset_cdf, torch.float64)
        rec.cond_cdf = self._ptr(dist.conditional_cdf, torch.float64)
        rec.func = self._ptr(dist.func, torch.float64)
        rec.integral = float(dist.integral)
        rec.cos_rows, rec.dcos = self._ptr(cos_rows, torch.float64), self._ptr(dcos, torch.float64)
        return rec

    # ------------------------------------------------------------------------------------ queries
    @staticmethod
    def _vectors(n: int, *named: tuple[str, torch.Tensor, int]) -> list[torch.Tensor]:
        out = []
        for name, t, width in named:
            shape = (n, width) if width else (n,)
            if tuple(t.shape) != shape or t.device.type != "cpu":
                raise ValueError(f"native lights: {name} must be {shape} on the CPU, "
                                 f"got {tuple(t.shape)} on {t.device}")  # fmt: skip
            out.append(t.to(torch.int64 if not t.is_floating_point() else torch.float32).contiguous())
        return out

    def sample_li_split(
        self, p: torch.Tensor, n: torch.Tensor, u_select: torch.Tensor, u: torch.Tensor
    ) -> tuple[LightSetSample, torch.Tensor]:
        """:meth:`LightSet.sample_li_split`: one sample per occupied slot, and the row of ``p`` each belongs to."""
        num = p.shape[0]
        pc, nc, us, uc = self._vectors(num, ("p", p, 3), ("n", n, 3), ("u_select", u_select, 0), ("u", u, 2))
        m = self.lights.split_lights
        count = torch.zeros(num, dtype=torch.int32)
        f3 = [torch.zeros(num * m, 3) for _ in range(4)]
        pdf = torch.zeros(num * m)
        flags = [torch.zeros(num * m, dtype=torch.uint8) for _ in range(3)]
        fn = function("trt_light_sample", [_P, _I64, _P, _P, _P, _P, _P, _P, _P, _P, _P, _P, _P, _P, _P, _INT])
        if num:
            call(fn, ctypes.byref(self.record), num, pc.data_ptr(), nc.data_ptr(), us.data_ptr(), uc.data_ptr(),
                 count.data_ptr(), f3[0].data_ptr(), f3[1].data_ptr(), pdf.data_ptr(), flags[0].data_ptr(),
                 f3[2].data_ptr(), f3[3].data_ptr(), flags[1].data_ptr(), flags[2].data_ptr(),
                 torch.get_num_threads())  # fmt: skip
        used = (torch.arange(m)[None, :] < count[:, None].long()).reshape(-1)
        rows = used.nonzero().flatten()
        owner = rows // m
        dt = p.dtype

        def pick(t: torch.Tensor) -> torch.Tensor:
            return t.index_select(0, rows)

        sample = LightSetSample(
            pick(f3[0]).to(dt), pick(f3[1]).to(dt), pick(pdf).to(dt), pick(flags[0]).bool(), pick(f3[2]).to(dt),
            pick(f3[3]).to(dt), pick(flags[1]).bool(), pick(flags[2]).bool(),
        )  # fmt: skip
        return sample, owner

    def sample_li(self, p: torch.Tensor, n: torch.Tensor, u_select: torch.Tensor, u: torch.Tensor) -> LightSetSample:
        """:meth:`LightSet.sample_li` (one sample per shading point; the light set must not split)."""
        if self.lights.split_lights > 1:
            raise ValueError("sample_li on a splitting light set: use sample_li_split")
        return self.sample_li_split(p, n, u_select, u)[0]

    def hit_emission(
        self, prim: torch.Tensor, x: torch.Tensor, ng: torch.Tensor, direction: torch.Tensor, prev_p: torch.Tensor,
        prev_n: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
        """:meth:`LightSet.hit_emission`: ``(radiance (N,3), light-sampling pdf (N,))``."""
        num = x.shape[0]
        args = self._vectors(num, ("prim", prim, 0), ("x", x, 3), ("ng", ng, 3), ("direction", direction, 3),
                             ("prev_p", prev_p, 3), ("prev_n", prev_n, 3))  # fmt: skip
        rad, pdf = torch.empty(num, 3), torch.empty(num)
        fn = function("trt_light_hit_emission", [_P, _I64, _P, _P, _P, _P, _P, _P, _P, _P, _INT])
        if num:
            call(fn, ctypes.byref(self.record), num, *(a.data_ptr() for a in args), rad.data_ptr(), pdf.data_ptr(),
                 torch.get_num_threads())  # fmt: skip
        return rad.to(x.dtype), pdf.to(x.dtype)

    def escape_emission(
        self, direction: torch.Tensor, prev_p: torch.Tensor, prev_n: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`LightSet.escape_emission`: the environments' radiance and combined pdf along escaping rays."""
        num = direction.shape[0]
        args = self._vectors(num, ("direction", direction, 3), ("prev_p", prev_p, 3), ("prev_n", prev_n, 3))
        rad, pdf = torch.empty(num, 3), torch.empty(num)
        fn = function("trt_light_escape_emission", [_P, _I64, _P, _P, _P, _P, _P, _INT])
        if num:
            call(fn, ctypes.byref(self.record), num, *(a.data_ptr() for a in args), rad.data_ptr(), pdf.data_ptr(),
                 torch.get_num_threads())  # fmt: skip
        return rad.to(direction.dtype), pdf.to(direction.dtype)

    def selection_pmf(self, p: torch.Tensor, n: torch.Tensor, light: torch.Tensor) -> torch.Tensor:
        """:meth:`LightSet.selection_pmf`: the probability (N,) of choosing ``light`` at ``(p, n)``."""
        num = p.shape[0]
        pc, nc, lc = self._vectors(num, ("p", p, 3), ("n", n, 3), ("light", light, 0))
        out = torch.empty(num)
        fn = function("trt_light_selection_pmf", [_P, _I64, _P, _P, _P, _P, _INT])
        if num:
            call(fn, ctypes.byref(self.record), num, pc.data_ptr(), nc.data_ptr(), lc.data_ptr(), out.data_ptr(),
                 torch.get_num_threads())  # fmt: skip
        return out.to(p.dtype)
