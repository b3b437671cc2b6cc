"""What every law's design reads: the basis and the rules.

:class:`DesignBasis` (:mod:`.basis`: the nominal model, the declared
uncertainty, the reference, the timing, the limits, and the bounds along the
reference) and the rules the laws' designs share (:mod:`.rules`: the PD part,
the robust gain, the boundary layer, the adaptation rate).
"""

from robust_ctrl.design.basis import DesignBasis

__all__ = ["DesignBasis"]
