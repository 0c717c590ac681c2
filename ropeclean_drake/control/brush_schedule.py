"""The DOB's and the SMC's settings scheduled on the brush's commanded speed (not in the
thesis).

The brush (``ropeclean_drake.physics.brush``, Sec. 5.1.2) pushes the contact once a turn, at f_b = rpm/60,
a speed the unit commands and so knows before it starts. Where the DOB's Q is near 1 but rolling
off (about 0.85-1.1 of its cut-off with binomial coefficients), the inner loop 1 - Q + Q P/Pn is
sensitive to the contact: on a stiff, lightly damped wall it amplifies the brush's tone 2-4 times
over what the contact alone passes, and the SMC's switching term chases that ripple into a limit
cycle; the wall is overloaded and the supervisor takes over (docs/montecarlo.md, "What bounds the p95"). A
design's cut-off suits the thesis's brush (100 rpm) and may sit right on a faster one. So a
design may carry stages: above a brush speed, other DOB and SMC settings replace its own (a step,
not an interpolation: an interpolated cut-off would carry the DOB's sensitive band along with the
brush). Each stage is a fixed linear design, certified on its own (``ropeclean analyse --gains``).

A notch on the measured force at f_b, the other way to stop the loop answering the brush, was
measured worse (docs/montecarlo.md): the notch's phase lag just below f_b, where the DOB's loop crosses over,
moves the amplification there (52 N/mm at 3 Hz for a 230 rpm notch on a stiff wall).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from ..config import ConfigError, load_dataclass


@dataclasses.dataclass
class BrushStage:
    """Above ``above_rpm`` of commanded brush speed, the ``dob`` and ``smc`` settings given (keys of
    ``DobConfig`` and ``SmcConfig``) replace the design's."""

    above_rpm: float
    dob: dict[str, Any] = dataclasses.field(default_factory=dict)
    smc: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if not (math.isfinite(self.above_rpm) and self.above_rpm >= 0):
            raise ConfigError(f"brush_schedule: above_rpm must be a speed >= 0 (rpm), got {self.above_rpm!r}")


def check_schedule(stages) -> None:
    """Refuse a schedule whose speeds are not strictly increasing."""
    speeds = [stage.above_rpm for stage in stages]
    if any(b <= a for a, b in zip(speeds, speeds[1:])):
        raise ConfigError(f"brush_schedule: above_rpm must increase from stage to stage, got {speeds}")


def stage_for(stages, rpm: float):
    """The stage in force at brush speed ``rpm``: the last whose ``above_rpm`` is below it, or None."""
    chosen = None
    for stage in stages:
        if rpm > stage.above_rpm:
            chosen = stage
    return chosen


def apply_stage(dob, smc, stage, where: str = "brush_schedule"):
    """(DobConfig, SmcConfig) with ``stage``'s settings over ``dob`` and ``smc`` (each checked by
    its config class: an unknown key or a bad value is refused, naming ``where``)."""
    if stage is None:
        return dob, smc
    return (load_dataclass(type(dob), {**dataclasses.asdict(dob), **stage.dob}, f"{where}.dob"),
            load_dataclass(type(smc), {**dataclasses.asdict(smc), **stage.smc}, f"{where}.smc"))


def stage_ranges(config, low_rpm: float, high_rpm: float) -> list:
    """[(from rpm, to rpm, DobConfig, SmcConfig)]: the settings a controller design (a
    ``ControllerConfig``) runs over each part of the brush speeds [low_rpm, high_rpm], its own first."""
    edges = [stage.above_rpm for stage in config.brush_schedule if low_rpm < stage.above_rpm < high_rpm]
    bounds = [low_rpm] + edges + [high_rpm]
    out = []
    for lo, hi in zip(bounds, bounds[1:]):
        dob, smc = apply_stage(config.dob, config.smc, stage_for(config.brush_schedule, 0.5 * (lo + hi)))
        out.append((lo, hi, dob, smc))
    return out
