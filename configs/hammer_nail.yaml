# The hammer demo (seed 000's example): offline, on the embedded defaults.
# The capture is a simulated single-view depth scan of a hammer that is a different model than the
# twin; make your own with `twinframe capture simulate --task hammer_nail --seed 7 --out data/hammer_capture.ply`.
flow: feature
task: "please put a nail in the wall"
real_object:
  point_cloud: data/hammer_capture.ply
