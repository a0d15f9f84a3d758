# Bandai Namco Research's motion dataset 1, walk takes (CC BY-NC 4.0, (c) 2022 Bandai Namco Research
# Inc.; Kobayashi et al., arXiv:2306.08861), by name: the registered data set is fetched on first use
# (8.6 MB, 30 files, checked against the registry's SHA-256) into $SDTG_DATA_DIR or the user cache
# dir, then used offline; a verified copy in the shared mocap folder is used as it is.
# $SDTG_DATA_MIRROR replaces the download's base URL. The pair is chosen as in data=bvh: by a
# measured style value (right-hand height), the anchor normal_001 and the take farthest from it.
defaults:
  - bvh
  - _self_

folder: null                 # null: the folder of data.dataset; a path here wins over data.dataset
dataset: bandai_dataset1_walk   # python -m sdtg.datasets list
unit: cm                     # the registry's unit (null: guessed from the skeleton)
