"""Controllers behind one interface: :class:`Controller`.

Importing this package registers every law (:mod:`.registry`); the order of
the imports below is the order of the benchmark's tables. What a law of
one's own needs is here too: :class:`Controller`, :class:`LawBatch`, its
gains (:class:`Gain`, :func:`gains`), :class:`TwinInputs` and
:func:`register` (``docs/adding_a_law.md``).
"""

# isort: off
from robust_ctrl.controllers import smc  # noqa: F401 - each module registers
from robust_ctrl.controllers import pd_smc  # noqa: F401
from robust_ctrl.controllers import adaptive_pd_smc  # noqa: F401
from robust_ctrl.controllers import pd  # noqa: F401
from robust_ctrl.controllers import computed_torque  # noqa: F401
from robust_ctrl.controllers import super_twisting  # noqa: F401

# isort: on
from robust_ctrl.controllers.base import (
    BatchState,
    Controller,
    Gain,
    LawBatch,
    TrackingState,
    TwinInputs,
    gains,
)
from robust_ctrl.controllers.registry import (
    controller_names,
    make_controller,
    register,
    registration,
)

#: The built-in controller keys, in table order (a law registered later is in
#: ``controller_names()``, which every default reads when a call is made).
CONTROLLER_NAMES = controller_names()

__all__ = [
    "CONTROLLER_NAMES",
    "BatchState",
    "Controller",
    "Gain",
    "LawBatch",
    "TrackingState",
    "TwinInputs",
    "controller_names",
    "gains",
    "make_controller",
    "register",
    "registration",
]
