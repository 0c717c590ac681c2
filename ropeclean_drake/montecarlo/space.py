"""The tuner's search space and what a candidate must meet before it is run: the
certificates over the band, and "no worse" within NOMINAL_TOLERANCE of the thesis's gains."""

from __future__ import annotations

from ..analysis.robust_design import Requirements, certificates
from ..config import load_dataclass
from ..control import ControllerConfig
from ..control.smc import SmcConfig
from .distributions import load_distributions

NOMINAL_TOLERANCE = 0.02   # "no worse": at most 2 % above the baseline's STD (the runs' repeatability)

SPACE = {   # name: (low, high), log-uniform; the thesis's values lie inside
    "M": (200.0, 5000.0), "B": (5e3, 3e5), "k0": (1e4, 1e6), "kp": (0.5, 50.0), "kd": (1e-3, 0.5),
    "ki": (0.5, 100.0), "eta": (0.5, 30.0), "cutoff_hz": (0.3, 6.0),
    "lam": (0.1, 10.0), "switching_gain": (1e-3, 40e-3), "layer_slope": (0.02e-3, SmcConfig().layer_slope),
}
Q_KINDS = ("butterworth", "binomial")


def design_from_params(p: dict) -> dict:
    """The controller YAML mapping (``ControllerConfig`` keys) of a point of ``SPACE``."""
    return {"gains": {k: float(p[k]) for k in ("M", "B", "k0", "kp", "kd", "ki", "eta")},
            "dob": {"cutoff_hz": float(p["cutoff_hz"]), "kind": p["kind"]},
            "smc": {"c": 1.0, "lam": float(p["lam"]), "switching_gain": float(p["switching_gain"]),
                    "boundary_layer": float(p["switching_gain"] / p["layer_slope"])}}


def suggest(trial) -> dict:
    p = {name: trial.suggest_float(name, lo, hi, log=True) for name, (lo, hi) in SPACE.items()}
    p["kind"] = trial.suggest_categorical("kind", Q_KINDS)
    return p


def config_certificates(config: ControllerConfig, requirements=None) -> dict:
    """``robust_design.certificates`` of a controller's gains and DOB over the band of
    ``requirements`` (default: ``Requirements.covering`` the default distributions)."""
    req = requirements or Requirements.covering(load_distributions("default"))
    return certificates(config.impedance_gains(), config.dob, req=req)


def design_certificates(design: dict, requirements=None) -> dict:
    """``config_certificates`` of a controller mapping (a design's YAML: gains, dob), loaded once."""
    return config_certificates(load_dataclass(ControllerConfig, {**design, "allow_unstable_gains": True}, "design"),
                               requirements)
