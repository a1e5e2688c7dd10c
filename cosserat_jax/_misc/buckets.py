"""Size buckets: one compiled program per bucket of sizes, not one per size.

Every distinct array shape is a new XLA compilation, and on a 2-core CPU compiling a solve
takes seconds while running it takes milliseconds.  Problems are therefore padded to a few
sizes: rods to `padded_elements` elements (`_padding`), arrays of path points or samples to
`power_of_two_bucket` rows.  The buckets of rods stay narrow because a dense Newton
iteration costs O(N^2) (benchmarks/README.md measures the trade).
"""

PAD_MULTIPLE = 8
"""Rods above 8 elements are padded to a multiple of this many elements (`padded_elements`)."""


def padded_elements(n: int) -> int:
    """The element count a rod of ``n`` elements is solved with: 8 for ``n <= 8``, else
    ``n`` rounded up to a multiple of `PAD_MULTIPLE`."""
    if n <= PAD_MULTIPLE:
        return PAD_MULTIPLE
    return -(-n // PAD_MULTIPLE) * PAD_MULTIPLE


def power_of_two_bucket(n: int, minimum: int = 128) -> int:
    """The smallest power of two ``>= n``, at least `minimum`: row counts of padded arrays
    (path states, elastica samples), so that arrays of many lengths share a few programs."""
    return max(int(minimum), 1 << max(int(n) - 1, 0).bit_length())
