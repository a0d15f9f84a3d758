"""Motion data: BVH I/O, skeletons, rotation maths, pose features, the procedural walker, style measures."""
from sdtg.motion.motion import Motion, Skeleton
from sdtg.motion.bvh import BVHError, read_bvh, write_bvh
from sdtg.motion.skeleton import estimate_floor_height, resample, select_joints

__all__ = ["Motion", "Skeleton", "BVHError", "read_bvh", "write_bvh", "select_joints", "resample",
           "estimate_floor_height"]
