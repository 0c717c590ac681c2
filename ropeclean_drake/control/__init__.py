"""Force controllers of Sec. 4.1-4.2: FTIC, DOB, SMC, and ``make_controller``."""

from .builder import MODES, ControllerConfig, RobustnessWarning, check_controller, make_controller
from .dob import DobConfig
from ..model.gains import PRESETS, ImpedanceGains
from .smc import SmcConfig

__all__ = ["ControllerConfig", "make_controller", "check_controller", "RobustnessWarning", "MODES", "PRESETS", "ImpedanceGains", "DobConfig", "SmcConfig"]
