# bt-assembly adapt: what changed against the tree and gains in base (bt_assembly/skills/overlay.py)
tree:
  nodes:
    PushAlongBore:
      blend_rate: 1.6715374809991197
      jam_force_n: 5.510456904616912
      timeout_s: 23.87878633527099
      max_pose_lead_m: 0.014118767676990463
gains:
  insert:
    kp_x:
    - 16.08717629410822
    - 16.08717629410822
    - 16.08717629410822
    - 16.08717629410822
    - 16.08717629410822
    - 16.08717629410822
    kp_f:
    - 0.010675639233826247
    - 0.000253921670151966
    - 0.0
    - 0.04275418332074474
    - 0.13601382784600627
    - 0.0
base:
  tree: trees/assembly.yaml
  gains: controllers/nominal.yaml
