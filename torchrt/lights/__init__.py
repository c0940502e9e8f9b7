"""Lights: sampling routines from a shading point (pdfs per unit solid angle)."""

from torchrt.lights.sampling import (
    LightSample,
    point_light_sample,
    sphere_area_pdf,
    sphere_area_sample,
    sphere_cone_pdf,
    sphere_cone_sample,
    triangle_area_pdf,
    triangle_area_sample,
)

__all__ = [
    "LightSample",
    "point_light_sample",
    "sphere_area_pdf",
    "sphere_area_sample",
    "sphere_cone_pdf",
    "sphere_cone_sample",
    "triangle_area_pdf",
    "triangle_area_sample",
]
