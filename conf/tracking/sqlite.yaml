# Embedded tracking: one SQLite file in the project root (absolute path, resolved at runtime), so
# every job of a sweep and `mlflow ui --backend-store-uri sqlite:///mlflow.db` see the same store.
uri: sqlite:///${sdtg.root:}/mlflow.db
# One experiment per data set unless a preset or the user names one: walker, the registered data
# set's name (data.dataset) or the BVH folder's name (experiments/data_label.py).
experiment: ${sdtg.data_label:${data.kind},${oc.select:data.dataset,null},${oc.select:data.folder,null}}
artifact_location: ${sdtg.root:}/mlartifacts   # used when the experiment is created
# Where this run's MLflow calls happen: inline (this process), sidecar (a second process that imports
# MLflow and opens the store while the job fits) or auto: sidecar for a single run, inline in a sweep
# (docs/experiments.md, "Tracking in a second process").
process: auto
