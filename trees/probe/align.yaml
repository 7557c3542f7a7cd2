# The probing strategy before the adaptive Align (trees/align.yaml), kept to compare the two on
# the same seeds: every move crawls under the contact lead limit, the probe always runs.
# Align: find the bore entrance under tilt and offset by compliant probing with F/T feedback.
#  1. approach a probing site on the fixture top, next to the detected hole;
#  2. make contact under force control;
#  3. probe: press with torque nulling until the peg face lies flat -> the in-hand tilt and the
#     fixture tilt (read from kinematics) correct the controller's tip model;
#  4. retract, centre the corrected tip over the detected entrance along the estimated axis;
#  5. engage: push with lateral compliance so the chamfer centres the peg -> x_g^align.
# If the peg already dropped into the bore while making contact, the search is skipped.
include: [../conditions.yaml]
skills:
  Align:
    pre: [{ref: grasped}, {ref: above_hole}]
    post: [{ref: aligned}]
    invariants: [{ref: healthy}, {ref: grasped}, {ref: grip_holds}, {ref: force_ok},
                 {ref: in_workspace}, {ref: on_time}]
    action:
      type: Sequence
      name: AlignSteps
      params: {memory: true}
      children:
        - {type: Approach, name: ApproachProbeSite,
           params: {height_m: 0.012, offset_m: [0.041, 0.0], timeout_s: 8.0, planned: false}}
        - {type: MakeContact, name: TouchFixture, params: {detect_n: 3.0, timeout_s: 5.0}}
        - type: Choose
          name: SearchUnlessEngaged
          params: {}
          children:
            - when: {ref: aligned}
              do: {type: Retract, name: StayEngaged, params: {lift_m: 0.0}}
            - else:
                type: Sequence
                name: Search
                params: {memory: true}
                children:
                  # no residual while probing: it is a measurement (settling of torque and rate)
                  - {type: ProbeTilt, name: ProbeTilt, params: {timeout_s: 6.0, gains: probe_slow}}
                  - {type: Retract, name: Lift, params: {lift_m: 0.01, planned: false}}
                  - {type: CenterOverHole, name: CenterOverEntrance,
                     params: {height_m: 0.0015, tol_m: 0.0005, timeout_s: 8.0, residual: shared,
                             planned: false}}
                  - {type: Engage, name: EngageEntrance,
                     params: {engage_depth_m: 0.004, residual: shared, gains: engage_lateral}}
