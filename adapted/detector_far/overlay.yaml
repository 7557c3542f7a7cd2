# bt-assembly adapt: what changed against the tree and gains in base (bt_assembly/skills/overlay.py)
tree:
  param_sets:
    engage:
      grace_s: 1.0482709242667125
      engage_depth_m: 0.006656974489186347
      max_pose_lead_m: 0.001239959896251974
      touch_n: 3.252988684306353
    spiral:
      pitch_m: 0.0020482428999052385
      capture_pitch_frac: 0.9519571486250393
      max_radius_m: 0.006324818612381426
      drop_m: 0.0014497607006984778
      timeout_s: 17.615853936571348
base:
  tree: trees/assembly.yaml
  gains: controllers/nominal.yaml
