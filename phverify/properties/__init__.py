"""Property checks, run in this order for each scheme. Each module has NAME, GROUP
(the ``--checks`` word that selects it) and ``check(ctx) -> Finding``.
Adding a property is adding a module here."""
from . import assumption_1, energy_balance, invertibility, manifold, steady_state, strict_dissipativity, turnpike

PROPERTIES = [invertibility, energy_balance, manifold, assumption_1, strict_dissipativity, steady_state, turnpike]
GROUPS = ("structure", "energy", "manifold", "dissipativity", "turnpike")
