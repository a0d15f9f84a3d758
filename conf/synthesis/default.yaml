# Synthesis (sdtg.synthesis.synthesize) at a grid of style values.
thetas: [0.0, 0.25, 0.5, 0.75, 1.0]   # P = 1: numbers; P > 1: lists of P numbers
targets: null                # requests in the style measure's unit (m for hand height, m/s for speed), met through
                             #   a calibration theta -> measure fitted on the synthesis at `thetas`: null (none) |
                             #   interior (the training takes' range at 25/50/75 %) | a list of values (P > 1: lists)
calibration_thetas: null     # the grid the calibration is fitted on (synthesised motion only); null = thetas
joint_calibration: null      # also meet targets through maps fitted jointly over the dimensions (P >= 2: cross-effects): null | grid | linear | quadratic | a list of them
style_path: null             # a walk whose theta follows keyframes (cycles), e.g. {times: [0, 8], thetas: [0, 1], n_cycles: 8}
n_cycles: 8                  # repetitions of the gait cycle in the state path (>= 8: long enough to see a walk curve, issue 21)
cycle: jump                  # jump (best mean log-probability per transition of the jump chain, self-loops removed: keeps a long-held state, docs/long_walks.md) | mean (of the chain itself: skipped the landing state at N = 16) | probable (paper: most probable; favours 2-state shuffles on real takes, docs/mlpg.md)
method: keypose              # keypose (paper: Hermite curve through state means) | mlpg (ML trajectory, uses the covariances)
mixture: dominant            # dominant (heaviest component) | weighted (keypose: weight-averaged mean) | em (mlpg: EM over components)
max_state_frames: 100        # cap on a state's expected hold 1/(1 - a_jj): a one-state model has a_jj = 1
foot_lock: false             # also measure the synthesis after pinning planted feet (two-bone IK); raw skate is kept
planted_feet: false          # keep the feet the states put down still: mlpg a soft constraint of the ML trajectory (sdtg.synthesis.planted_feet); keypose the ankles pinned where they land by two-bone IK after the curve (sdtg.synthesis.keypose_planting; docs/long_walks.md)
planted_sigma_m_s: 0.02      # the constraint's standard deviation of a planted foot's speed, m/s
planted_phase_bins: 3        # contact probabilities per third of each state's hold (1: per state)
planted_by_style: true       # those probabilities as lines in theta, so a foot is planted where the style lands it (StateContacts.phase_lines; docs/long_walks.md); false = pooled over the styles
accelerations: true          # mlpg only: the states' accelerations as a delta-delta window (sdtg.synthesis.StateAccelerations): swings that do not stomp (docs/long_walks.md)
accelerations_phase_bins: 3  # their Gaussians per third of each state's hold (1: per state)
floor: true                  # mlpg: no foot under the captures' floor, planted feet at their contact height (sdtg.synthesis.FloorLevels); keypose with planted_feet: the pinned ankles at the captures' contact height (false: the curve's heights)
min_part_frames: 0           # mlpg only (3 for N = 16 fits: every bound 73 -> 89 %, but N = 8 93 -> 84 %): no part of a state's hold shorter than this many frames in the phase means, accelerations and contacts (a hold of h frames has clip(floor(h / s), 1, B) parts; docs/long_walks.md); 0 = B parts on every hold
mean_phase_min_part_frames: null     # the phase means' own spacing; null = min_part_frames
accelerations_min_part_frames: null  # the accelerations' own spacing; null = min_part_frames (3 alone: DTG N = 16 every bound 73 -> 82 %, N = 8 93 -> 96 %, but diag N = 8 98 -> 78 %: off by default; docs/long_walks.md)
mean_phase_bins: 3           # mlpg only: B >= 1 = each frame's means shifted by the mean residual of its part (of B) of its state's hold, so a state that spans a swing rises and falls (sdtg.synthesis.PhaseMeans; docs/long_walks.md); 0 = the states' means on every frame of their hold
mean_phase_interpolate: true   # mlpg only: the frames' means a straight line between the parts' middle frames instead of one step per part
mean_phase_passes: true      # mlpg only: learn the parts' means from whole passes through a state only (sdtg.synthesis.passing_frames: no take-end runs, no returns j-k-j); false = every run
mean_phase_context: false    # mlpg only: the phase means per visit context too (the states before and after the run, sdtg.synthesis.visit_context), so a state the training takes visit in two parts of their cycle is not their blend (docs/long_walks.md, PCA-10)
keypose_phase_bins: 0        # keypose only: 0 = the paper's key poses (state means); B >= 1 = B key poses per state, one per part of its hold, so the feet lift (sdtg.synthesis.PhaseKeyPoses)
keypose_tangents: velocity   # keypose only: the Hermite curve's slopes at the key poses: velocity (the paper: the keys' velocity dims) | limited (those limited so no interval overshoots its keys, Fritsch-Carlson) | spline (a C2 cubic spline through the keys) (sdtg.synthesis.tangents)
keypose_phase_context: false  # keypose only: the phase key poses per visit context too (as mean_phase_context for mlpg)
keypose_planted_blend: swing      # keypose with planted_feet: a pin's correction carried across each swing to the next landing (smoothstep) | fade (faded out over keypose_planted_blend_frames, as synthesis.foot_lock)
keypose_planted_blend_frames: 4   # keypose with planted_feet: frames over which a pin fades in before its contact run and out after it (fade only; both: the smoothing of the root's lowering)
keypose_planted_anchor: landing   # keypose with planted_feet: each contact run pinned where the foot lands (its first frame) | mean (its mean position)
keypose_min_key_frames: 0    # keypose only: no two key poses of a hold closer than this many frames (a short hold's parts merged into fewer keys); 0 = B keys per hold
heading_hold: true           # heading root: correct the yaw rate so the walk turns per metre as the training takes do (a line in theta, sdtg.synthesis.TurningTarget); the model's own turning is logged as heading_unheld_deg_per_10m
