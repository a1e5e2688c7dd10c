"""Solvers that know nothing about rods: Newton with a kept exact tangent, the block
tridiagonal linear solver, the tangent's eigen-check, load stepping and the pseudo-arclength
engine.  Their settings are small `eqx.Module`s passed into the entry functions."""
