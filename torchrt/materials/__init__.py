"""Materials: BSDFs in the local shading frame (eval includes the cosine; pdf per unit solid angle)."""

from torchrt.materials.bsdfs import (
    conductor_fresnel,
    diffuse_eval,
    diffuse_pdf,
    diffuse_sample,
    rough_conductor_eval,
    rough_conductor_pdf,
    rough_conductor_sample,
)

__all__ = [
    "conductor_fresnel",
    "diffuse_eval",
    "diffuse_pdf",
    "diffuse_sample",
    "rough_conductor_eval",
    "rough_conductor_pdf",
    "rough_conductor_sample",
]
