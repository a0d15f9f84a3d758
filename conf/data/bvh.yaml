# A folder of BVH files with one style value per file, given or measured.
# Default: the paper's setting on the shared Bandai walks -- two takes labelled 0 and 1, chosen
# by a *measured* style value (right-hand height above the root), not by their labels: the
# anchor normal_001 and the take farthest from it on that axis (docs/experiments.md lists
# every take's measured values).
kind: bvh
folder: ${sdtg.mocap:}/bandai_dataset1_walk   # $SDTG_MOCAP_DIR or <project root>/../shared/data/mocap
dataset: null                # or a registered data set (python -m sdtg.datasets list), used when folder is null
files: null                  # list of file names in folder; null = every *.bvh there
styles: null                 # null = measured by style_measure; else one number per file (list, files order)
                             #   or a mapping {file name: value}
style_measure: hand_height_right   # a key of sdtg.motion.styles.STYLE_MEASURES
scale: unit                  # unit: training values min..max -> 0..1 (theta grid 0..1 spans them); raw: as measured
select: farthest             # all | extremes (lowest + highest value) | farthest (anchor + the take farthest from it)
                             #   | pair (training pair data.pair of the rule below; docs/experiments.md "Training pairs")
anchor: dataset-1_walk_normal_001.bvh   # for select=farthest; null, or a file not in the folder: the take of
                             #   lowest style value (with a warning naming data.anchor)
pair: 0                      # select=pair: which training pair (0 = the widest); a bad index lists them all
min_pair_span: 0.05          # select=pair: a pair's measured values differ by at least this (measure units:
                             #   metres for hand height, 0.05 = 5 cm)
other_style_heldout: null    # select=pair: held-out takes of the styles not trained on: null = all of them,
                             #   k = k of them spread over the measured range (bounds the cost)
n_train_takes: null          # select=all: train on K takes spread over the measured range (null = all);
                             #   theta is scaled over every candidate, so it is the same at every K
min_frames: 60               # takes shorter than this are skipped (normal_002 has 31 frames)
min_style_gap: 0.05          # training values must span at least this (measure units) when scale=unit
label_pattern: '^dataset-1_walk_(?P<label>.+)_\d+\.bvh$'   # how a style label is read from a file name
                             #   (matching no file: the name without its take number, with a warning;
                             #   names it does not match while others do: between the shared prefix and take number);
                             #   on the command line quote it whole: 'data.label_pattern="^(?P<label>[a-z]+)_\d+\.bvh$"'
holdout: null                # a style label: its takes leave training and become the held-out set
heldout_takes: null          # one_per_style: of every style with two or more takes, the last-named is held out
                             #   (every style still trains; the held-out takes are placed on the style axis)
on_error: raise              # a BVH file that cannot be read: raise (one line, exit 2) | skip (left out, logged)
heldout_files: []            # takes scored as held-out (log-likelihood, DTW error) at their measured style;
                             #   they never train (with files: null they leave the candidates)
unit: null                   # length unit: null = guessed per file from the skeleton's standing height;
                             #   a name (m, cm, mm, in) or metres per file unit (e.g. 0.0564)
