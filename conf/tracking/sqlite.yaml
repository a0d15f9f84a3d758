# Embedded tracking: one SQLite file in the project root (absolute path, resolved at runtime), so
# every job of a sweep and `mlflow ui --backend-store-uri sqlite:///mlflow.db` see the same store.
uri: sqlite:///${sdtg.root:}/mlflow.db
experiment: sdtg
artifact_location: ${sdtg.root:}/mlartifacts   # used when the experiment is created
