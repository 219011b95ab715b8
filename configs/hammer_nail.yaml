# The hammer demo (the feature paper's example): offline, on the embedded defaults.
# The capture is a simulated single-view depth scan of a hammer that is a different model than the
# twin, made with: twinframe capture simulate --task hammer_nail --seed 7 --out configs/data/hammer_nail_capture.ply --json
# (data/hammer_nail_truth.json holds its ground-truth frame; configs/tasks/ has one config per task).
flow: feature
task: "please put a nail in the wall"
real_object:
  point_cloud: data/hammer_nail_capture.ply
