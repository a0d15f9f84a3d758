# The procedural walker (sdtg.motion.walker): the embedded default data set, nothing to download.
# Its style knobs are known exactly, so interpolation has ground truth.
kind: walker
style_keys: [arm_raise]      # knobs that form theta, in order (P = number of keys)
train:                       # one training walk per entry; theta = its values of style_keys
  - {arm_raise: 0.0}
  - {arm_raise: 1.0}
heldout:                     # held-out walks (their own noise seeds): log-likelihood, DTW error against the walk
  - {arm_raise: 0.0}         #   at a training theta: within_style (the same style, another take)
  - {arm_raise: 0.25}        #   across theta: other_style -- several, so a model that ignores theta (the
  - {arm_raise: 0.5}         #   same motion at every theta) scores worse here, which one walk at 0.5,
  - {arm_raise: 0.75}        #   the middle of the pair, cannot show; at the synthesis grid's thetas, so
  - {arm_raise: 1.0}         #   their synthesis is the grid's (no extra cost; mlpg is ~1.4 s a theta)
base_style: {}               # knobs shared by every walk (the rest: sdtg.motion.walker.WalkStyle defaults)
n_frames: 200                # frames per walk
fps: 33.3                    # the paper's capture rate
noise: 1.0                   # degrees of smooth joint-angle noise on the upper body (0: exactly periodic)
seed: ${hmm.seed}              # noise seed of the first walk (follows hmm.seed, so seeds vary the data too);
                             # walk k of train uses seed + k, held-out seed + 100 + k
style_measure: hand_height_right   # sdtg.motion.styles measure that follows the first knob
