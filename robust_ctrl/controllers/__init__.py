"""Controllers behind one interface: :class:`Controller`.

Importing this package registers every law (:mod:`.registry`); the order of
the imports below is the order of the benchmark's tables.
"""

# isort: off
from robust_ctrl.controllers import smc  # noqa: F401 - each module registers
from robust_ctrl.controllers import pd_smc  # noqa: F401
from robust_ctrl.controllers import adaptive_pd_smc  # noqa: F401
from robust_ctrl.controllers import pd  # noqa: F401
from robust_ctrl.controllers import computed_torque  # noqa: F401
from robust_ctrl.controllers import super_twisting  # noqa: F401

# isort: on
from robust_ctrl.controllers.registry import controller_names

#: Every controller key, in table order.
CONTROLLER_NAMES = controller_names()
