"""Shape aliases used in signatures (jaxtyping).

`X` arrays are indexed ``[node, director, xyz]`` with ``director`` in
``(d0*, d1*, d2*)``; element director arrays are indexed ``[i, xyz]`` with
``i = 0..5`` for ``(d_0, ..., d_5)`` of Eq. (69).
"""

from jaxtyping import Array, Bool, Float, Int

Directors = Float[Array, "nodes 3 3"]
ElementDirectors = Float[Array, "6 3"]
ElementArray = Float[Array, " elements"]
Vector = Float[Array, "3"]
Tensor = Float[Array, "3 3"]
Scalar = Float[Array, ""]
FreeVector = Float[Array, " free"]
Mask = Bool[Array, "nodes 3 3"]
Index = Int[Array, " k"]

__all__ = [
    "Directors",
    "ElementDirectors",
    "ElementArray",
    "Vector",
    "Tensor",
    "Scalar",
    "FreeVector",
    "Mask",
    "Index",
]
