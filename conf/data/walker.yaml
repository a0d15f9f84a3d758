# The procedural walker (sdtg.motion.walker): the embedded default data set, nothing to download.
# Its style knobs are known exactly, so interpolation has ground truth.
kind: walker
style_keys: [arm_raise]      # knobs that form theta, in order (P = number of keys)
train:                       # one training walk per entry; theta = its values of style_keys
  - {arm_raise: 0.0}
  - {arm_raise: 1.0}
heldout:                     # walks at unseen styles: held-out log-likelihood, exact interpolation error
  - {arm_raise: 0.5}
base_style: {}               # knobs shared by every walk (the rest: sdtg.motion.walker.WalkStyle defaults)
n_frames: 200                # frames per walk
fps: 33.3                    # the paper's capture rate
noise: 1.0                   # degrees of smooth joint-angle noise on the upper body (0: exactly periodic)
seed: ${hmm.seed}              # noise seed of the first walk (follows hmm.seed, so seeds vary the data too);
                             # walk k of train uses seed + k, held-out seed + 100 + k
style_measure: hand_height_right   # sdtg.motion.styles measure that follows the first knob
