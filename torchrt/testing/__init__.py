"""Test helpers that ship with the library: brute-force oracles (and, later, the chi-square harness)."""

from torchrt.testing.oracle import brute_force_closest_hit

__all__ = ["brute_force_closest_hit"]
