"""The brush-wall contact: the 'contact' factor of Pn(s) = servo x (ke + be s), Eq. (4.23).

One description, in SI, for both simulated stations (the multibody pads' point contact, the linear
station's ke and be) and the analysis (``loops.contact_plant``); the Monte-Carlo draws it as scales
of the identified contact (``ContactConfig.scaled``)."""

from __future__ import annotations

import dataclasses
from typing import Literal

from ..config import ConfigError
from . import thesis
from .units import CONTACT_DAMPING, CONTACT_STIFFNESS


DISTURBANCE_MODELS = ("wall-push", "plant-input")


@dataclasses.dataclass
class ContactConfig:
    """Stiffness ke (N/m) and damping be (N s/m) of the contact at the operating force F0 (N; the
    multibody pads' Hunt-Crossley d F0 = be there), the pads' lateral Coulomb coefficient (~0
    for a spinning brush), and where the wall's displacement w enters (``disturbance``):

    - ``wall-push`` (this project's physics): the wall pushes the pad through the contact's spring
      and damper, ke w + be w', onto the servo, which yields (``physics.drive.disturbance_to_force``);
    - ``plant-input`` (the thesis's own model, Eq. 4.18-4.21 and Fig. 4.20): w is added to the
      plant's input, F = Pn (u_t + w); the linear station only.
    """

    stiffness: float = CONTACT_STIFFNESS   # N/m, ke = 2.29 N/mm
    damping: float = CONTACT_DAMPING       # N s/m, be = 0.062 N s/mm, at the operating force below
    operating_force: float = thesis.FORCE_REFERENCE
    friction: float = 0.0
    disturbance: Literal["wall-push", "plant-input"] = "wall-push"

    def __post_init__(self):
        if not (self.stiffness > 0 and self.damping >= 0 and self.operating_force > 0 and self.friction >= 0):
            raise ConfigError(f"contact parameters must be positive: {self}")
        if self.disturbance not in DISTURBANCE_MODELS:
            raise ConfigError(f"contact.disturbance must be one of {list(DISTURBANCE_MODELS)}, got {self.disturbance!r}")

    @staticmethod
    def scaled(ke_scale: float = 1.0, be_scale: float = 1.0) -> "ContactConfig":
        """The identified contact (2.29 N/mm, 0.062 N s/mm) with its stiffness and damping scaled."""
        return ContactConfig(stiffness=ke_scale * CONTACT_STIFFNESS, damping=be_scale * CONTACT_DAMPING)

    def scales(self) -> tuple[float, float]:
        """(ke, be) as multiples of the identified contact: b0 and b1 of Pn scale by them."""
        return self.stiffness / CONTACT_STIFFNESS, self.damping / CONTACT_DAMPING
