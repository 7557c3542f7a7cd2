# bt-assembly adapt: what changed against the tree and gains in base (bt_assembly/skills/overlay.py)
tree:
  param_sets:
    touch:
      detect_n: 12.588282361173864
      speed_m_s: 0.009896264788273927
      timeout_s: 13.361796647901745
    probe:
      timeout_s: 19.470420528631337
      max_flat_height_m: 0.0004941511175981331
    engage:
      touch_n: 5.67426368055592
  conditions:
    aligned:
      max_lateral_force_n: 18.10974057442356
      max_torque_nm: 1.8993813925404097
gains:
  contact:
    f_des:
    - 0.0
    - 0.0
    - -11.877852592827116
    - 0.0
    - 0.0
    - 0.0
  probe:
    f_des:
    - 0.0
    - 0.0
    - -7.79598500415407
    - 0.0
    - 0.0
    - 0.0
  engage:
    f_des:
    - 0.0
    - 0.0
    - -15.522400027370683
    - 0.0
    - 0.0
    - 0.0
base:
  tree: trees/assembly.yaml
  gains: controllers/nominal.yaml
