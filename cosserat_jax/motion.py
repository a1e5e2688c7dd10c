"""Vibration, the released cantilever and the thrown rod: `cosserat_jax.paper` under its earlier
module name (kept for one release)."""

from .paper._motion import (
    CLAMPED_FREE_ROOTS as CLAMPED_FREE_ROOTS,
    FREE_FREE_ROOTS as FREE_FREE_ROOTS,
    KINDS as KINDS,
    ReleaseResult as ReleaseResult,
    beam_root as beam_root,
    bernoulli_euler_hz as bernoulli_euler_hz,
    mode_kind as mode_kind,
    released_cantilever as released_cantilever,
    rigid_velocity as rigid_velocity,
    signal_frequency as signal_frequency,
    support_boundary as support_boundary,
    thrown_rod as thrown_rod,
    vibration as vibration,
)
