"""The ``--checks`` words, in pipeline order (no imports: the command line reads them cheaply)."""

GROUPS = ("structure", "energy", "manifold", "dissipativity", "turnpike", "mpc")
DEFAULT_GROUPS = GROUPS[:-1]   # the closed-loop MPC check runs only when asked for (--checks ...,mpc or `phverify mpc`)
