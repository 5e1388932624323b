"""Contact stability of a posture: static equilibrium in friction cones, margins, torque feasibility.

    from stages.stability import StabilityEvaluator, ContactPoint
    evaluator = StabilityEvaluator(model, params["stability"], friction=model_params["friction"])
    result = evaluator.evaluate(q, contacts)   # -> StabilityResult

See stages/stability/measure.py for the definitions of the margins.
"""

from stages.stability.measure import (ContactPoint, StabilityEvaluator, StabilityResult,
                                      point_contacts_on_frame, rectangle_corners)

__all__ = ["ContactPoint", "StabilityEvaluator", "StabilityResult", "point_contacts_on_frame",
           "rectangle_corners"]
