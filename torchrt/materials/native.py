"""A :class:`~torchrt.materials.table.MaterialTable` in the native library: eval, pdf, sample and albedo per lane.

:class:`NativeMaterials` packs the table's materials, textures and rough-plastic tables into the
records of ``csrc/bsdf.h`` once, and answers :meth:`~NativeMaterials.eval_pdf`,
:meth:`~NativeMaterials.sample` and :meth:`~NativeMaterials.albedo` with the signatures and results of
the table's own methods (within float32 rounding: ``tests/materials/test_native_bsdfs.py``). The
same records feed the path tracer's kernel (:mod:`torchrt.integrators.native_path`). Every tensor
is checked (dtype, device, shape) before its pointer is taken.
"""

from __future__ import annotations

import ctypes
from typing import Any

import torch

from torchrt.materials.plastic import rough_plastic_tables
from torchrt.materials.record import BSDFSample
from torchrt.materials.table import MaterialTable, albedo_texture
from torchrt.native import call, function
from torchrt.scene.specs import MaterialSpec, TextureSpec

__all__ = ["KINDS", "NativeMaterials", "TrtMaterial", "TrtMaterials", "TrtTexture"]

#: Material types in the order of ``trt::bsdf::Kind``.
KINDS = ("diffuse", "conductor", "roughconductor", "dielectric", "roughdielectric", "plastic", "roughplastic")
_WRAP = ("repeat", "mirror", "clamp")
_F3 = ctypes.c_float * 3
_P = ctypes.c_void_p


class TrtTexture(ctypes.Structure):
    """``TrtTexture`` of ``csrc/bsdf.h``."""

    _fields_ = [
        ("type", ctypes.c_int32), ("wrap", ctypes.c_int32), ("nearest", ctypes.c_int32), ("height", ctypes.c_int32),
        ("width", ctypes.c_int32), ("to_uv", ctypes.c_double * 6), ("color0", _F3), ("color1", _F3), ("data", _P),
    ]  # fmt: skip


class TrtMaterial(ctypes.Structure):
    """``TrtMaterial`` of ``csrc/bsdf.h``."""

    _fields_ = [
        ("kind", ctypes.c_int32), ("twosided", ctypes.c_int32), ("beckmann", ctypes.c_int32),
        ("visible", ctypes.c_int32), ("has_fresnel", ctypes.c_int32), ("delta_only", ctypes.c_int32),
        ("tex_colour", ctypes.c_int32), ("tex_alpha", ctypes.c_int32), ("tex_albedo", ctypes.c_int32),
        ("table", ctypes.c_int32), ("alpha", ctypes.c_double), ("eta", ctypes.c_double), ("r_int", ctypes.c_double),
        ("colour", _F3), ("cond_eta", _F3), ("cond_k", _F3), ("albedo", _F3), ("albedo_factor", _F3),
    ]  # fmt: skip


class TrtMaterials(ctypes.Structure):
    """``TrtMaterials`` of ``csrc/bsdf.h``."""

    _fields_ = [
        ("materials", _P), ("count", ctypes.c_int64), ("textures", _P), ("num_textures", ctypes.c_int64),
        ("tables", _P), ("shape_material", _P), ("num_shapes", ctypes.c_int64),
        ("num_regularized_half", ctypes.c_int64),
    ]  # fmt: skip


def _f3(x: Any) -> Any:
    values = torch.as_tensor(x, dtype=torch.float32).reshape(-1).tolist()
    return _F3(*values)


#: Which parameter is a material type's colour.
_COLOUR = {"diffuse": "reflectance", "conductor": "specular_reflectance", "roughconductor": "specular_reflectance",
           "plastic": "diffuse_reflectance", "roughplastic": "diffuse_reflectance"}  # fmt: skip


class NativeMaterials:
    """The native twin of a :class:`~torchrt.materials.table.MaterialTable` (same material ids).

    Args:
        table: the table (its specs, shape map and regularized copies).

    Raises:
        ValueError: a material type the native kernels do not know.
    """

    def __init__(self, table: MaterialTable) -> None:
        self.table = table
        self._keep: list[torch.Tensor] = []
        self._textures: list[TrtTexture] = []
        self._texture_index: dict[int, int] = {}
        tables: list[torch.Tensor] = []
        recs = [self._material(spec, tables) for spec in table.specs]
        self._materials = (TrtMaterial * max(len(recs), 1))(*recs)
        self._texture_array = (TrtTexture * max(len(self._textures), 1))(*self._textures)
        flat = torch.cat(tables) if tables else torch.zeros(1)
        self._tables = flat.to(torch.float32).contiguous()
        self._shape_material = table.shape_material.to(device="cpu", dtype=torch.int64).contiguous()
        half = len(table.specs) // 2 if table.num_regularized > 0 else 0
        self.record = TrtMaterials(
            ctypes.addressof(self._materials), len(recs), ctypes.addressof(self._texture_array), len(self._textures),
            self._tables.data_ptr(), self._shape_material.data_ptr(), self._shape_material.numel(), half,
        )  # fmt: skip
        self.count = len(recs)

    # ------------------------------------------------------------------------------------ packing
    def _texture(self, tex: TextureSpec) -> int:
        key = id(tex)
        if key in self._texture_index:
            return self._texture_index[key]
        m = tex.params["to_uv"].to(torch.float64)
        rec = TrtTexture()
        rec.to_uv = (ctypes.c_double * 6)(*[float(v) for v in (m[0, 0], m[0, 1], m[0, 2], m[1, 0], m[1, 1], m[1, 2])])
        if tex.type == "bitmap":
            data = tex.params.get("data")
            if data is None:
                raise ValueError(f"bitmap {tex.params['filename']}: its pixels were not loaded (load the scene file)")
            data = data.to(device="cpu", dtype=torch.float32).contiguous()
            self._keep.append(data)
            rec.type, rec.data = 1, data.data_ptr()
            rec.height, rec.width = int(data.shape[0]), int(data.shape[1])
            rec.wrap = _WRAP.index(tex.params["wrap_mode"])
            rec.nearest = int(tex.params["filter_type"] == "nearest")
        elif tex.type == "checkerboard":
            rec.type = 0
            rec.color0, rec.color1 = _f3(tex.params["color0"]), _f3(tex.params["color1"])
        else:
            raise ValueError(f"unknown texture {tex.type!r}; known: bitmap, checkerboard")
        self._texture_index[key] = len(self._textures)
        self._textures.append(rec)
        return self._texture_index[key]

    def _material(self, spec: MaterialSpec, tables: list[torch.Tensor]) -> TrtMaterial:
        rec = TrtMaterial()
        rec.albedo = _f3(spec.albedo.float())
        rec.tex_colour = rec.tex_alpha = rec.tex_albedo = rec.table = -1
        found = albedo_texture(spec)
        if found is not None:
            rec.tex_albedo, rec.albedo_factor = self._texture(found[0]), _f3(found[1])
        inner = spec
        while inner.type == "twosided":
            rec.twosided = 1
            inner = inner.params["bsdf"]
        if inner.type not in KINDS:
            raise ValueError(f"material type {inner.type!r} has no native kernel; known: {', '.join(KINDS)}")
        p = inner.params
        rec.kind = KINDS.index(inner.type)
        rec.beckmann = int(p.get("distribution", "ggx") == "beckmann")
        rec.visible = int(bool(p.get("sample_visible", True)))
        rec.delta_only = int(inner.type in ("conductor", "dielectric"))
        colour = p.get(_COLOUR.get(inner.type, ""), None)
        if isinstance(colour, TextureSpec):
            rec.tex_colour = self._texture(colour)
        elif colour is not None:
            rec.colour = _f3(colour)
        alpha = p.get("alpha", 0.0)
        if isinstance(alpha, TextureSpec):
            rec.tex_alpha = self._texture(alpha)
        else:
            rec.alpha = max(float(alpha), 1e-4)
        if "eta" in p and "k" in p and isinstance(p["eta"], torch.Tensor):
            rec.has_fresnel, rec.cond_eta, rec.cond_k = 1, _f3(p["eta"]), _f3(p["k"])
        if "int_ior" in p:
            rec.eta = float(p["int_ior"]) / float(p["ext_ior"])
        if inner.type == "roughplastic":
            table, r_int = rough_plastic_tables(float(rec.alpha), float(rec.eta), p.get("distribution", "ggx"))
            rec.table = sum(t.numel() for t in tables)
            rec.r_int = float(r_int)
            tables.append(table.to(torch.float32))
        return rec

    # ------------------------------------------------------------------------------------ queries
    @staticmethod
    def _ids(mat: torch.Tensor) -> torch.Tensor:
        if mat.ndim != 1 or mat.device.type != "cpu":
            raise ValueError(f"native materials need (N,) CPU material ids, got {tuple(mat.shape)} on {mat.device}")
        return mat.to(torch.int64).contiguous()

    @staticmethod
    def _vector(name: str, t: torch.Tensor, n: int, width: int) -> torch.Tensor:
        shape = (n, width) if width else (n,)
        if tuple(t.shape) != shape or t.device.type != "cpu" or not t.is_floating_point():
            raise ValueError(f"native materials: {name} must be a {shape} CPU float tensor, got "
                             f"{tuple(t.shape)} {t.dtype} on {t.device}")  # fmt: skip
        return t.to(torch.float32).contiguous()

    def eval_pdf(
        self, mat: torch.Tensor, wo: torch.Tensor, wi: torch.Tensor, with_pdf: bool = True,
        uv: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor | None]:  # fmt: skip
        """:meth:`MaterialTable.eval_pdf`: ``f cos`` (N,3) and (with ``with_pdf``) the pdf (N,) per unit solid angle."""
        m = self._ids(mat)
        n = m.shape[0]
        wo_c, wi_c = self._vector("wo", wo, n, 3), self._vector("wi", wi, n, 3)
        uv_c = None if uv is None else self._vector("uv", uv, n, 2)
        f, pdf = torch.empty(n, 3), torch.empty(n)
        fn = function("trt_bsdf_eval_pdf", [_P, ctypes.c_int64, _P, _P, _P, _P, _P, _P, ctypes.c_int])
        if n:
            call(fn, ctypes.byref(self.record), n, m.data_ptr(), wo_c.data_ptr(), wi_c.data_ptr(),
                 uv_c.data_ptr() if uv_c is not None else None, f.data_ptr(), pdf.data_ptr(),
                 torch.get_num_threads())  # fmt: skip
        return f.to(wo.dtype), (pdf.to(wo.dtype) if with_pdf else None)

    def sample(
        self, mat: torch.Tensor, wo: torch.Tensor, u_lobe: torch.Tensor, u: torch.Tensor, uv: torch.Tensor | None = None
    ) -> BSDFSample:
        """:meth:`MaterialTable.sample`: a direction per lane in the local frame, with its weight and pdf."""
        m = self._ids(mat)
        n = m.shape[0]
        wo_c, ul_c, u_c = self._vector("wo", wo, n, 3), self._vector("u_lobe", u_lobe, n, 0), self._vector("u", u, n, 2)
        uv_c = None if uv is None else self._vector("uv", uv, n, 2)
        wi, weight, pdf = torch.empty(n, 3), torch.empty(n, 3), torch.empty(n)
        valid, delta = torch.empty(n, dtype=torch.uint8), torch.empty(n, dtype=torch.uint8)
        fn = function("trt_bsdf_sample", [_P, ctypes.c_int64, _P, _P, _P, _P, _P, _P, _P, _P, _P, _P, ctypes.c_int])
        if n:
            call(fn, ctypes.byref(self.record), n, m.data_ptr(), wo_c.data_ptr(), ul_c.data_ptr(), u_c.data_ptr(),
                 uv_c.data_ptr() if uv_c is not None else None, wi.data_ptr(), weight.data_ptr(), pdf.data_ptr(),
                 valid.data_ptr(), delta.data_ptr(), torch.get_num_threads())  # fmt: skip
        dt = wo.dtype
        return BSDFSample(wi.to(dt), weight.to(dt), pdf.to(dt), valid.bool(), delta.bool())

    def albedo(self, mat: torch.Tensor, uv: torch.Tensor | None = None) -> torch.Tensor:
        """:meth:`MaterialTable.albedo`: (N,3) G-buffer albedo (textures at ``uv``, or their means without)."""
        m = self._ids(mat)
        n = m.shape[0]
        uv_c = None if uv is None else self._vector("uv", uv, n, 2)
        out = torch.empty(n, 3)
        fn = function("trt_bsdf_albedo", [_P, ctypes.c_int64, _P, _P, _P, ctypes.c_int])
        if n:
            call(fn, ctypes.byref(self.record), n, m.data_ptr(), uv_c.data_ptr() if uv_c is not None else None,
                 out.data_ptr(), torch.get_num_threads())  # fmt: skip
        return out
