# Tracking server: every job logs over HTTP to `mlflow server`, whose backend store is PostgreSQL
# and whose artifacts the server itself writes to a shared destination (--serve-artifacts), so
# workers need no database credentials and no shared folder. Never a SQLite file on a network
# file system. Starting one: README "Scaling out".
#   python -m experiments.run -m hydra/launcher=ray tracking=server tracking.uri=http://HOST:5000 ...
# or set SDTG_TRACKING_URI in the driver's environment (hydra/launcher=ray forwards the resolved
# value to its workers).
uri: ${oc.env:SDTG_TRACKING_URI,http://127.0.0.1:5000}
experiment: sdtg
artifact_location: null   # the server decides (mlflow-artifacts:/...): uploads go through it
