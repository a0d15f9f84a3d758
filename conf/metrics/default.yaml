# Metric settings (sdtg.metrics), physical units.
contact_height_cm: 3.0       # foot contact: height above the foot's own floor (docs/contacts.md calibration)
contact_speed_m_s: 1.5       # foot contact: speed bound (a faster foot is in swing)
skate_speed_m_s: 0.5         # skating threshold (GMD/MDM definition)
dtw_band: null               # Sakoe-Chiba band (frames) for DTW errors; null = unconstrained
style_measure: ${data.style_measure}   # measure compared against the linear interpolation target
heldout_attribution: false   # held-out log-likelihood split per dimension and per covariance variant
                             #   (sdtg.metrics.density_attribution) into heldout_attribution.json
