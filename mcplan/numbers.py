"""The one way a float is written into text: 12 significant digits, so outputs are the same on every machine.

Two x86 machines with the same package versions can compute a value one or
two ulp apart (another libm or BLAS kernel); ``repr`` then writes two
different strings ("0.000529330201357199" / "0.0005293302013571991").
Rounding to 12 significant digits keeps far more precision than any
quantity here has (m, rad, kg, N, s) while a last-bit difference almost
never crosses a rounding boundary.  A magnitude below 1e-15 is round-off of
an exact zero, and -0 is written as 0.
"""

from __future__ import annotations

import math

SIGNIFICANT_DIGITS = 12
ZERO_BELOW = 1e-15


def canonical_float(value: float) -> float:
    """``value`` rounded to SIGNIFICANT_DIGITS, tiny magnitudes and -0 as 0.0 (NaN and inf unchanged)."""
    value = float(value)
    if not math.isfinite(value):
        return value
    if abs(value) < ZERO_BELOW:
        return 0.0
    return float(f"{value:.{SIGNIFICANT_DIGITS}g}") + 0.0  # + 0.0 turns -0.0 into 0.0


def format_float(value: float) -> str:
    """The text of ``canonical_float(value)``, trailing zeros dropped ('0', '50', '0.5', '5.29330201357e-05')."""
    return f"{canonical_float(value):.{SIGNIFICANT_DIGITS}g}"


def canonical_floats(obj):
    """A copy of a JSON-able structure with every float through canonical_float (for JSON text artifacts)."""
    if isinstance(obj, float):
        return canonical_float(obj)
    if isinstance(obj, dict):
        return {key: canonical_floats(value) for key, value in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [canonical_floats(value) for value in obj]
    return obj
