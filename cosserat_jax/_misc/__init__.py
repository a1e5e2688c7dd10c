"""Helpers below the model: array namespaces, argument checks, small linear algebra, scalar
searches and the size buckets of compiled programs.  Nothing here knows about rods."""
