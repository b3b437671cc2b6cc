"""Robot descriptions shipped with robust_ctrl: the paper's SCARA, its closed form."""

from robust_ctrl.robots.closed_form import ClosedFormScara
from robust_ctrl.robots.scara import ScaraParameters, load_scara, write_scara_urdf

__all__ = ["ClosedFormScara", "ScaraParameters", "load_scara", "write_scara_urdf"]
