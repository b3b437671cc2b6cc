"""Robot descriptions shipped with robust_ctrl."""
