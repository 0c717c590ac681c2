"""The loop analysis of Sec. 4.1.2-4.2.1.5 (Routh-Hurwitz, margins, robust stability of the DOB).

The thesis's transfer functions and stability tests live in the model layer,
``ropeclean_drake.model.loops``, below both the controllers (which check their gains with them)
and the analysis; this module offers the same names.
"""

from ..model.loops import (
    Q_COEFFICIENTS, validate_transfer_function, nominal_plant, q_filter, q_filter_shape,
    uncertainty_weight, impedance_controller, characteristic_polynomial, routh_hurwitz,
    thesis_condition_value, thesis_sufficient_condition, check_gains, check_loop, open_loop,
    error_from_wall, error_from_reference, final_values,
    complementary_with_dob, closed_loop_from_reference, hinf_norm, robust_stability,
    largest_stable_cutoff, margins, closed_loop_poles, plant_in_band, loop_polynomial, loop_stable)

__all__ = ["Q_COEFFICIENTS", "validate_transfer_function", "nominal_plant", "q_filter", "q_filter_shape", "uncertainty_weight", "impedance_controller", "characteristic_polynomial", "routh_hurwitz", "thesis_condition_value", "thesis_sufficient_condition", "check_gains", "check_loop", "open_loop", "error_from_wall", "error_from_reference", "final_values", "complementary_with_dob", "closed_loop_from_reference", "hinf_norm", "robust_stability", "largest_stable_cutoff", "margins", "closed_loop_poles", "plant_in_band", "loop_polynomial", "loop_stable"]
