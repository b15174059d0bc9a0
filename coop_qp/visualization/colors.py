"""The viewer's colours, and the torque-ratio colour map of the joint rings.

Colours are chosen to stay apart in hue, so that a picture (or a test reading one) can
tell the parts apart: orange object, blue applied forces, purple internal forces, neutral
grey arms on a near-white background, and joint rings from green through yellow to red.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

OBJECT_COLOUR = 0xFF8C00  # dark orange
ARM_COLOUR = 0x8C939D  # steel grey
FORCE_COLOUR = 0x1F5FFF  # blue: force applied by a hand on the object
INTERNAL_COLOUR = 0xA020F0  # purple: internal (squeezing) part of that force
REFERENCE_COLOUR = 0x303030  # near black: the scale arrow of the legend
PUSH_COLOUR = 0xE02020  # red: a push of the world on the object ([perturbations] pushes)
BACKGROUND_TOP = (1.0, 1.0, 1.0)
BACKGROUND_BOTTOM = (0.86, 0.88, 0.91)

# Torque-ratio map |tau| / tau_limit -> RGB, piecewise linear through these stops.
_RATIO_STOPS = np.array([0.0, 0.5, 1.0])
_RATIO_COLOURS = np.array(
    [
        [0.10, 0.75, 0.20],  # green: idle joint
        [1.00, 0.85, 0.00],  # yellow: half the limit
        [0.90, 0.05, 0.05],  # red: at (or beyond) the limit
    ]
)


def torque_ratio_colours(ratio: npt.ArrayLike) -> np.ndarray:
    """RGB colours in [0, 1] of torque ratios ``|tau| / tau_limit``.

    Args:
        ratio: (...,) torque ratios [-]; values above one (commands beyond the limit, which
            the actuator clamps) are drawn as one.

    Returns:
        (..., 3) RGB colours: green at 0, yellow at 0.5, red at 1 and above.
    """
    r = np.clip(np.asarray(ratio, dtype=float), 0.0, 1.0)
    if not np.all(np.isfinite(r)):
        raise ValueError(f"torque ratios must be finite, got {ratio!r}.")
    return np.stack([np.interp(r, _RATIO_STOPS, _RATIO_COLOURS[:, k]) for k in range(3)], axis=-1)


def rgb_to_hex(rgb: npt.ArrayLike) -> int:
    """The ``0xRRGGBB`` integer of an RGB colour in [0, 1]."""
    r, g, b = (int(round(255 * float(np.clip(c, 0.0, 1.0)))) for c in np.asarray(rgb).ravel()[:3])
    return (r << 16) | (g << 8) | b
