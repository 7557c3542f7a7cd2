# bt-assembly adapt: what changed against the tree and gains in base (bt_assembly/skills/overlay.py)
tree:
  param_sets:
    center:
      tol_m: 0.0017718467104980214
    engage:
      grace_s: 1.956649927104301
      engage_depth_m: 0.006951011927372027
      max_pose_lead_m: 0.0017824542985619338
      touch_n: 1.178757674789117
    spiral:
      pitch_m: 0.0026411005749659576
      capture_pitch_frac: 0.1685230490878443
      max_radius_m: 0.006654929396587097
      drop_m: 0.001295321647585194
      timeout_s: 12.69850557602875
gains:
  engage:
    kp_x:
    - 79.19433603615428
    - 79.19433603615428
    - 79.19433603615428
    - 79.19433603615428
    - 79.19433603615428
    - 79.19433603615428
    kp_f:
    - 0.002
    - 0.002
    - 0.002
    - 0.0
    - 0.0
    - 6.871493926976253
base:
  tree: trees/assembly.yaml
  gains: controllers/nominal.yaml
