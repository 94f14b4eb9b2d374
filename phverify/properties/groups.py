"""The ``--checks`` words, in pipeline order (no imports: the command line reads them cheaply)."""

GROUPS = ("structure", "energy", "manifold", "dissipativity", "turnpike")
