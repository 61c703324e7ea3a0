# Monte Carlo chunks on a dask.distributed cluster (client.map over the same chunks as loky;
# results are bit-identical). address: null starts a LocalCluster on 127.0.0.1.
defaults:
  - base_executor
  - _self_

backend: dask
