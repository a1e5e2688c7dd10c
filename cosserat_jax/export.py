"""Shapes to files: `cosserat_jax.io` under its earlier module name (kept for one release)."""

from .io._export import save_npz as save_npz, save_vtp as save_vtp, section_corners as section_corners
