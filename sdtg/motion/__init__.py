"""Motion data: BVH I/O, skeletons, pose features, the procedural walker, style measures."""
from sdtg.motion.motion import Motion, Skeleton
from sdtg.motion.bvh import BVHError, read_bvh, write_bvh

__all__ = ["Motion", "Skeleton", "BVHError", "read_bvh", "write_bvh"]
