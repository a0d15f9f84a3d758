"""Messages about the style axis that several data modules give (one wording, with units and keys to set)."""
from __future__ import annotations


def style_gap_message(measure: str, span: float, min_gap) -> str:
    """Why training takes too close on the style axis are refused, in the measure's unit, and what to set."""
    from sdtg.motion.styles import measure_unit

    unit = measure_unit(measure)
    shown = f"{span:.3g} {unit}" + (f" ({100 * span:.3g} cm)" if unit == "m" else "")
    return (f"their measured {measure} spans {shown}, less than data.min_style_gap = {min_gap} {unit}: the takes "
            "are not distinct on this style axis, so theta = 0..1 would stretch noise. Choose takes farther apart "
            "(python -m experiments.mocap_styles lists every take's measured values; data.style_measure picks "
            f"another measure), lower data.min_style_gap (in {unit}), or give the style values yourself with "
            "data.styles (a list, one value per file, or a mapping {file: value})")
