# MLflow tracking on an embedded sqlite store (./mlflow.db, artifacts in ./mlruns);
# MLFLOW_TRACKING_URI or uri override it. See it with: mlflow ui --backend-store-uri sqlite:///mlflow.db
defaults:
  - base_tracking
  - _self_
