# Bandai Namco Research's motion dataset 2, walk takes (CC BY-NC 4.0, (c) 2022 Bandai Namco Research
# Inc.; Kobayashi et al., arXiv:2306.08861), by name: fetched on first use (14 files, checked against
# the registry's SHA-256) into $SDTG_DATA_DIR or the user cache dir, then used offline. Offline
# before the first fetch, a run is refused with one line naming the unreachable server.
# Seven styles, two takes each; the pair: the anchor normal_008 and the take farthest from it in
# measured right-hand height.
defaults:
  - bvh
  - _self_

folder: null
dataset: bandai_dataset2_walk
unit: null                   # guessed from the skeleton (dataset 2 has not been checked here)
label_pattern: '^dataset-2_walk_(?P<label>.+)_\d+\.bvh$'
anchor: dataset-2_walk_normal_008.bvh
