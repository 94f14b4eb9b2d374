"""Property checks, run in this order for each scheme. Each module has NAME, GROUP
(the ``--checks`` word that selects it) and ``check(ctx) -> Finding``.
Adding a property is adding a module here."""
from . import energy_balance, invertibility

PROPERTIES = [invertibility, energy_balance]
GROUPS = ("structure", "energy", "manifold", "dissipativity", "turnpike")
