# `twinframe batch configs/batch_example.yaml`: many runs in one Prefect flow, with a summary table.
# Paths are relative to this file. One failing run does not stop the others.
runs:
  - hammer_nail.yaml
  - pointing_demo.yaml
  - {config: pointing_demo.yaml, set: ["task=point to the blue colour"], label: "pointing blue"}
sweep:                                   # every combination of the listed values
  config: hammer_nail.yaml
  set:
    stages.twin.seed: [1, 2, 3]
# batch:                                 # how the items run (the command line's --workers/--cluster win)
#   workers: 4                           # at once in worker processes here; default: the cores here
#   cluster: tcp://10.0.0.5:8786         # or a Dask scheduler (or local:N); see README "Batches"
#   retries: 1                           # re-runs of an item whose worker process died
