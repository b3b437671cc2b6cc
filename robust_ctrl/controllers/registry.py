"""Controller keys: each law registers its class, its design and Section 6's gains.

Adding a law is one module and one :func:`register` call at its end (and its
import in ``robust_ctrl/controllers/__init__.py``, which fixes the table
order), plus, for a law that runs in the compiled loop, its twin beside it
(``<law>.hpp``) under the key its batch names (``LawBatch.TWIN``); everything
that lists controllers — the benchmark, campaigns, the CLI,
:class:`~robust_ctrl.closed_loop.problem.TrackingProblem` — reads this registry.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from robust_ctrl._validation import FloatArray, check_type
from robust_ctrl.controllers.base import Controller
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.nominal import NominalModel

if TYPE_CHECKING:
    from robust_ctrl.design.basis import DesignBasis

#: Constructor keyword arguments of one law (gains as arrays of shape (nv,)).
Parameters = Mapping[str, Any]


@dataclass(frozen=True)
class DesignedLaw:
    """A design's outcome for one law.

    Attributes:
        parameters: Constructor keyword arguments.
        binding: Per joint, the constraint that set the gains
            (``"bandwidth"``, ``"zoh"``, ...), shape (nv,).
        reached: Per joint, the bandwidth the gains reach, in rad / s.
        notes: Lines the design report prints under the law.
    """

    parameters: Parameters
    binding: tuple[str, ...]
    reached: FloatArray
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class Registration:
    """One controller key.

    Attributes:
        name: The key, e.g. ``"smc_sat"``.
        label: Human name for tables and legends, e.g. ``"SMC (sat)"``.
        law: The controller class.
        model_based: The class takes the nominal model as first argument
            (else the number of degrees of freedom).
        design: Gains from what a user knows (:class:`DesignBasis`).
        paper: Section 6's gains for ``nv`` joints (the paper's scenario).
        options: Fixed keyword arguments that make this key (e.g.
            ``switching="sat"``).
        bound: The :class:`DesignBasis` bound the switching gain ``k`` must
            exceed (``"mismatch"`` for SMC, eq. 24-25; ``"required_torque"``,
            |rho|, for PD-SMC, Theorem 1), or None.
        envelope: The largest |tau| per joint the law may command near the
            reference with ``parameters``, in N m, shape (nv,): what must fit
            under the effort limits (e.g. SMC: the torque the reference needs
            plus its switching gain). None: the torque the reference needs.
        paper_note: What the paper's benchmark says of ``paper``'s gains when
            the paper gives none for this law (e.g. that they are designed);
            "" for Section 6's own gains.
    """

    name: str
    label: str
    law: Callable[..., Controller]
    model_based: bool
    design: Callable[[DesignBasis], DesignedLaw]
    paper: Callable[[int], Parameters]
    options: Mapping[str, Any] = field(default_factory=dict)
    bound: str | None = None
    envelope: Callable[[DesignBasis, Parameters], FloatArray] | None = None
    paper_note: str = ""

    def torque_envelope(self, basis: DesignBasis, parameters: Parameters) -> FloatArray:
        """The law's torque envelope (see ``envelope``), shape (nv,), N m."""
        if self.envelope is None:
            return basis.required_torque
        return self.envelope(basis, parameters)

    def build(self, nominal: NominalModel, parameters: Parameters) -> Controller:
        """A fresh controller with ``parameters``.

        Raises:
            ValueError: If a parameter is missing, unknown or out of range.
        """
        first = nominal if self.model_based else nominal.nv
        try:
            return self.law(first, **self.options, **parameters)
        except TypeError as error:
            raise ConfigurationError(f"parameters of {self.name!r}: {error}") from error


_REGISTRY: dict[str, Registration] = {}


def register(
    name: str,
    law: Callable[..., Controller],
    *,
    label: str,
    model_based: bool,
    design: Callable[[DesignBasis], DesignedLaw],
    paper: Callable[[int], Parameters],
    options: Mapping[str, Any] | None = None,
    bound: str | None = None,
    envelope: Callable[[DesignBasis, Parameters], FloatArray] | None = None,
    paper_note: str = "",
) -> None:
    """Add a controller key (see :class:`Registration` for the arguments).

    Raises:
        ValueError: If ``name`` is already registered.
    """
    if name in _REGISTRY:
        raise ConfigurationError(f"controller {name!r} is already registered")
    _REGISTRY[name] = Registration(
        name,
        label,
        law,
        model_based,
        design,
        paper,
        dict(options or {}),
        bound,
        envelope,
        paper_note,
    )


def controller_names() -> tuple[str, ...]:
    """Every registered key, in table order."""
    return tuple(_REGISTRY)


def registration(name: str) -> Registration:
    """The registration of ``name``.

    Raises:
        ValueError: If ``name`` is not registered (the message lists the keys).
    """
    check_type("name", name, str, "controller key (str)")
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ConfigurationError(
            f"unknown controller {name!r}; choose from {controller_names()}"
        ) from None


def label(name: str) -> str:
    """Human name of a key (for tables and legends)."""
    return registration(name).label


def make_controller(
    name: str, nominal: NominalModel, parameters: Parameters
) -> Controller:
    """The controller ``name`` with ``parameters``.

    Model-free laws only read ``nominal.nv`` from the nominal model.

    Raises:
        ValueError: If ``name`` is unknown or the parameters do not fit.
    """
    return registration(name).build(nominal, parameters)
