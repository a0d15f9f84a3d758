# Metric settings (sdtg.metrics), physical units.
# Contact thresholds: null = calibrated per run on the training takes as the model saw them
# (sdtg.motion.contact.calibrate_contact_thresholds, docs/contacts.md); a number fixes it by hand.
contact_height_cm: null      # foot contact: height above the foot's own floor (calibrated: a quarter of the captures' lift, ~3 cm on Bandai)
contact_speed_m_s: 1.5       # foot contact: speed bound (a faster foot is in swing; loose on purpose, so sliding feet stay contacts)
skate_speed_m_s: null        # a contact foot faster than this skates (calibrated: the captures' 99th percentile; GMD/MDM used 0.5)
dtw_band: null               # Sakoe-Chiba band (frames) for DTW errors; null = unconstrained
style_measure: ${data.style_measure}   # measure compared against the linear interpolation target
heldout_attribution: false   # held-out log-likelihood split per dimension and per covariance variant
                             #   (sdtg.metrics.density_attribution) into heldout_attribution.json
style_estimator: likelihood  # how held-out takes are placed on the style axes (heldout_style_spearman):
                             #   likelihood (estimate_style: the HMM likelihood's maximum, every frame counted) |
                             #   between_takes (sdtg.model.between_takes: the take's component means against the
                             #   training takes' spread about the line; needs P + 2 training takes, else likelihood)
between_takes_shrinkage: 0.2 # between_takes: the identity's weight in the take deviations' pooled correlation
between_takes_residuals: in_sample  # between_takes: a training take's deviation from the line through every take
                             #   (in_sample, with the line's degrees of freedom) or from the line without it
                             #   (leave_one_out: the closed form e_k / (1 - h_k), as a held-out take's)
between_takes_directions: all  # between_takes: read every dimension of a take's component means (all) or only
                             #   the gradients of the style measures through the encoder at each component's
                             #   pose (measures: hand height through the arm's forward kinematics)
between_takes_reading: linear  # between_takes with directions measures: each component mean read along the measures'
                             #   gradients at the component's pose (linear) or by the measures' second-order model
                             #   about the model's pose at theta (quadratic: P = 2 hand 0.55 -> 0.65, P = 1 DTG
                             #   lower over all takes; docs/style_control.md)
