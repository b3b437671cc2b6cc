"""The paper's Section 6: its PD gains (shared by every PD-type law) and reference."""

from robust_ctrl.reference.joint_space import Sinusoid

#: Section 6 gains: kp = 300 I, kd = 60 I, gamma = kd^-1 kp = 5 I (eq. 36).
PAPER_KP = 300.0
PAPER_KD = 60.0
PAPER_GAMMA = 5.0
#: Adaptation rate of Section 6, L = 100 I.
PAPER_ADAPTATION_RATE = 100.0
#: Simulated time of Figures 3-6, in s.
PAPER_DURATION = 6.0


def paper_reference() -> Sinusoid:
    """q_d of eq. (67)-(70): offsets (-0.2, 0.3, -0.3, 0.1), amplitude 0.1, 1 rad/s.

    q_d1 = -0.2 + 0.1 sin t, q_d2..4 = offset + 0.1 cos t, the cosine exact
    (``waveform="cos"``), so dq_d(0) = (0.1, 0, 0, 0) with true zeros.
    """
    return Sinusoid(
        offset=[-0.2, 0.3, -0.3, 0.1],
        amplitude=[0.1, 0.1, 0.1, 0.1],
        frequency=1.0,
        phase=0.0,
        waveform=("sin", "cos", "cos", "cos"),
    )
