# bt-assembly adapt: what changed against the tree and gains in base (bt_assembly/skills/overlay.py)
tree:
  param_sets:
    center:
      tol_m: 0.00198225789538049
    engage:
      grace_s: 1.8752738039889079
      engage_depth_m: 0.008768499767895368
      max_pose_lead_m: 0.0009745733040447666
      touch_n: 1.6136402517296342
    spiral:
      pitch_m: 0.002456362021402255
      capture_pitch_frac: 0.42203533116646275
      max_radius_m: 0.009410172199245222
      drop_m: 0.0011467176087037736
      timeout_s: 14.62422699118015
gains:
  engage:
    kp_x:
    - 73.54297838049865
    - 73.54297838049865
    - 73.54297838049865
    - 73.54297838049865
    - 73.54297838049865
    - 73.54297838049865
    kp_f:
    - 0.002
    - 0.002
    - 0.002
    - 0.0
    - 0.0
    - 3.94403475385152
base:
  tree: trees/assembly.yaml
  gains: controllers/nominal.yaml
