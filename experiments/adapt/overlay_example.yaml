# An example overlay (the format of an adapted skill's overlay.yaml, bt_assembly/skills/overlay.py):
# a longer tilt-probe orientation lead in every node that uses the probe set, a shorter
# time-out of one engage node, and a softer engage press. Not a measured result: adapt
# writes overlay.yaml only into a folder whose skill beat the nominal on held-out seeds.
tree:
  param_sets: {probe: {max_rot_lead_rad: 0.06}}
  nodes: {EngageEntrance: {timeout_s: 2.0}}
gains:
  engage: {f_des: [0, 0, -6, 0, 0, 0]}
base: {tree: trees/assembly.yaml, gains: controllers/nominal.yaml}
