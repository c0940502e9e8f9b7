"""Shared fixtures: fixed-seed generators, dtypes, the bunny, and an eager traversal by default."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

# Small test batches run eagerly; the compiled step has its own equivalence tests.
os.environ.setdefault("TORCHRT_COMPILE", "0")

ROOT = Path(__file__).resolve().parents[1]
BUNNY = ROOT / "scenes" / "meshes" / "bunny.obj"


@pytest.fixture
def gen() -> torch.Generator:
    """A fixed-seed generator (tests never use the global RNG)."""
    return torch.Generator().manual_seed(1234)


@pytest.fixture(params=[torch.float32, torch.float64], ids=["f32", "f64"])
def dtype(request: pytest.FixtureRequest) -> torch.dtype:
    return request.param


@pytest.fixture(scope="session")
def bunny_mesh():
    import trimesh

    return trimesh.load(BUNNY, force="mesh", process=False)
