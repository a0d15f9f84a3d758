"""Units the report shows tracked style measures in (tracked in m, m/s, ...; shown in cm where that reads better)."""
from __future__ import annotations

#: Style measures shown in another unit than the one they are tracked in: name -> (scale, unit).
MEASURE_DISPLAY = {"hand_height_right": (100.0, "cm"), "hand_height_left": (100.0, "cm"),
                   "stride_length": (100.0, "cm"), "arm_swing_right": (100.0, "cm"),
                   "arm_swing_left": (100.0, "cm"), "speed": (1.0, "m/s"), "cadence": (1.0, "steps/min")}


def measure_display(measure: str | None) -> tuple[float, str]:
    """(scale, unit) that turns a tracked style measure (m, m/s, ...) into the unit the report shows."""
    return MEASURE_DISPLAY.get(str(measure), (1.0, ""))
