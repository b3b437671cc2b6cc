"""robust_ctrl: robust trajectory tracking of manipulators on Pinocchio."""
