"""Names MLflow refuses (issue 34): a letter named ``lane(|y|>0.1)`` became a parameter key that MLflow
rejected, and tracking went off for the whole run without a word."""

from __future__ import annotations

import pytest
from mlflow.utils.validation import _validate_metric_name, _validate_param_name

from repro.framework.tracking import mlflow_names

BAD = ["spec.labels.lane(|y|>0.1)", "spec.labels.x<0", "a" * 300, "spec.labels.über", "spec.labels.lane(|y|<0.1)"]
GOOD = ["spec.horizon", "abstraction.eta", "timings_s.synthesis", "P_f", "a b/c:d-e"]


def test_every_name_is_one_mlflow_accepts_and_distinct_names_stay_distinct():
    out = mlflow_names({k: 1 for k in BAD + GOOD})
    assert len(out) == len(BAD + GOOD)
    for name in out:
        _validate_param_name(name)
        _validate_metric_name(name)
    assert all(k in out for k in GOOD)            # valid names are kept as they are


def test_a_run_with_such_letters_is_tracked(tmp_path):
    import time

    from mlflow.entities import Metric, Param
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}")
    run = client.create_run(client.create_experiment("names"))
    now = int(time.time() * 1000)
    client.log_batch(run.info.run_id, params=[Param(k, "1") for k in mlflow_names({k: 1 for k in BAD})],
                     metrics=[Metric(k, 1.0, now, 0) for k in mlflow_names({k: 1 for k in BAD})])
    got = client.get_run(run.info.run_id).data
    assert len(got.params) == len(BAD) and len(got.metrics) == len(BAD)
    with pytest.raises(Exception):
        _validate_param_name(BAD[0])              # the raw name is the one MLflow refused
