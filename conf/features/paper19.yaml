# Pose vectors (sdtg.motion.features.PoseEncoder): the paper's 19 major joints, root position +
# velocity + exp maps + angular velocities = 120 dims, resampled to 33.3 fps.
joints: paper19
root: global                 # global (paper-literal) | heading (height + heading-frame velocity)
fps: 33.3
chart: mean                  # exp maps relative to each joint's mean training rotation | absolute (log R)
heading_smoothing: 0.0       # root=heading only: seconds of Gaussian smoothing of the heading (0: the pelvis' instantaneous yaw)
drop_near_constant: null     # a std (each dimension's own unit: rad, rad/s, cm, cm/s): dimensions whose
                             #   training std is below it leave the vector, decoded at their mean
drop_dependent: null         # a std: dimensions the other kept ones predict within it leave the vector,
                             #   decoded by regression (Bandai: Chest.rot ~ 2 Spine.rot); both are
                             #   sdtg.motion.reduced_encoder.ReducedPoseEncoder, listed in features_dropped.json
