# Tracking server: every job logs over HTTP to `mlflow server`, whose backend store is PostgreSQL
# and whose artifacts the server itself writes to a shared destination (--serve-artifacts), so
# workers need no database credentials and no shared folder. Never a SQLite file on a network
# file system. Starting one: README "Scaling out".
#   python -m experiments.run -m hydra/launcher=ray tracking=server tracking.uri=http://HOST:5000 ...
# or set SDTG_TRACKING_URI in the driver's environment (hydra/launcher=ray forwards the resolved
# value to its workers).
uri: ${oc.env:SDTG_TRACKING_URI,http://127.0.0.1:5000}
# One experiment per data set unless a preset or the user names one: walker, the registered data
# set's name (data.dataset) or the BVH folder's name (experiments/data_label.py).
experiment: ${sdtg.data_label:${data.kind},${oc.select:data.dataset,null},${oc.select:data.folder,null}}
artifact_location: null   # the server decides (mlflow-artifacts:/...): uploads go through it
# Where this run's MLflow calls happen: inline (this process), sidecar (a second process that imports
# MLflow and opens the store while the job fits) or auto: sidecar for a single run, inline in a sweep
# (docs/experiments.md, "Tracking in a second process").
process: auto
