"""Colours (RGBA, 0-255) and sizes of everything a run recording draws."""

from __future__ import annotations

Rgba = tuple[int, int, int, int]


def _palette(alpha: int, *rgb: tuple[int, int, int]) -> tuple[Rgba, ...]:
    """Colours of one opacity."""
    return tuple((r, g, b, alpha) for r, g, b in rgb)


CANDIDATE: Rgba = (60, 180, 75, 170)
EXECUTED: Rgba = (150, 150, 150, 235)
ADAPTED: Rgba = (230, 40, 40, 255)
REPLANNED: Rgba = (40, 120, 240, 200)
DOUBLE_SUPPORT: Rgba = (60, 180, 75, 255)
SINGLE_SUPPORT: Rgba = (50, 110, 230, 255)
STANDING: Rgba = (120, 120, 120, 255)
BLOCK: Rgba = (170, 150, 125, 70)
PATCH_PALETTE = _palette(
    150, (230, 200, 120), (225, 150, 85), (180, 140, 215), (95, 195, 195), (215, 125, 165)
)
"""Patch fills, by height level (translucent)."""
COM: Rgba = (255, 255, 255, 255)
COM_REFERENCE: Rgba = (255, 220, 120, 255)
ZMP: Rgba = (255, 60, 200, 255)
CAPTURE_POINT: Rgba = (0, 220, 255, 255)
MOVING_BOX: Rgba = (255, 200, 0, 255)
SOLE: dict[str, Rgba] = {"left": (120, 180, 255, 220), "right": (255, 160, 80, 220)}
PUSH: Rgba = (255, 80, 30, 255)
TRACKING_PALETTE = _palette(
    255, (255, 220, 120), (120, 220, 255), (255, 130, 200), (170, 255, 140), (200, 170, 255)
)
"""Colours of the tracked quantities, in turn."""

FOOTSTEP_HALF_THICKNESS = 0.002
"""Half thickness of a drawn footstep [m]."""
PLAN_LIFT = {"candidate": 0.003, "replanned": 0.0045, "executed": 0.006, "adapted": 0.009}
"""Height of each kind of footstep above its sole height, so that they stack [m]."""
SOLE_HALF_THICKNESS = 0.005
"""Half thickness of a drawn sole reference [m]."""
PATCH_LIFT = 0.002
"""Height of a drawn patch above its block's top [m]."""
MAX_PREDICTION_POINTS = 20
"""The ZMP prediction is drawn with at most this many points."""
FORCE_SCALE = 5e-4
"""Length of a contact-force arrow per newton [m/N]."""
PUSH_SCALE = 0.03
"""Length of a push arrow per m/s² of push acceleration [m/(m/s²)]."""
PUSH_SHOW_MIN = 0.3
"""A push arrow stays visible at least this long, however short the push [s]."""
BAND_LINES = 12
"""Horizontal lines that fill one timing band."""
SIDES = ("left", "right")
"""The feet, in the order of the per-side columns."""
