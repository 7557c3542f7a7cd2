# Align: find the bore entrance under tilt and offset with force/torque feedback, choosing the
# strategy from what the first contact shows.
#  1. fast planned approach to a probing site on the fixture top, beside the detected hole on
#     the side where the fixture's tilt does not change its height, 1.1 mm above the highest
#     contact that the scenario's declared in-hand and fixture tilts allow (declared_tilts:
#     the band grows with the declared tilts);
#  2. guarded descent to contact (slow only where contact is possible, stopped at 500 Hz), at
#     a speed whose first-tick impact stays within 1.5x the contact set's force (the impact
#     grows with the speed); a corner that lands softer than the detection threshold counts
#     as contact once the tip stalls (stall_s);
#  3. choose:
#     - the peg already dropped into the bore: done;
#     - the contact is as low as a nearly untilted peg makes it (flat_contact): engage
#       directly, without probing the tilt; when the peg sits on the fixture top instead,
#       spiral for the entrance; if that fails too, lift and probe after all, then centre,
#       engage and, on the fixture top again, spiral with the corrected tip model;
#     - otherwise probe: press with torque nulling until the peg face lies flat (the rotation
#       gives the in-hand and fixture tilts, which correct the controller's tip model); a
#       face that settles on its edge (the tip model corrected by that estimate still puts
#       the tip more than 0.8 mm above the fixture top) is turned on with a 0.03 N m kick
#       until it lands; a probe that turns the face away from flat (an in-hand tilt beyond the
#       pivot tilt atan(side / 2L), where the face lies wholly to one side of the tool axis)
#       stops, and the tree probes again from the mirrored tilt, about that tip model's
#       face centre (and the re-probe after a failed engage and spiral starts from the
#       mirrored estimate when the pivot tilt lies within the 0.2 rad bound); from then on
#       the tip model follows the peg's in-hand rotation that the slip sensor reads. The
#       face turns at most 0.2 rad/s (the orientation lead caps the turn, since a faster
#       corner-to-edge landing raises the peak force), and near its landing the
#       torque-nulling gain is scaled so that the far edge comes down at 3 mm/s
#       (landing_ramp_s: the landing's slap is otherwise the episode's peak force);
#  4. lift 3 mm (the probed face already lies square to the fixture: no corner swings down),
#     centre over the detected entrance along the estimated axis and engage with lateral and
#     yaw compliance; when the peg sits on the fixture top instead (detector error beyond the
#     chamfer), spiral over the error region until it drops in, then engage.
include: [conditions.yaml]
# Named parameter sets (bt_assembly/skills/param_sets.py): the values the nodes of one kind
# share, written once; a node takes a set with `use: NAME` and its own keys override the set's.
param_sets:
  # the probing site: 1.1 mm above the highest contact the declared tilts allow, beside the
  # detected hole on the side where the fixture's tilt does not change its height
  probe_site:
    type: Approach
    params: {height_m: 0.0011, declared_tilts: true, offset_m: [0.0, 0.041]}
  # the guarded touch: its speed keeps the first tick's impact within 1.5x the contact set's 6 N
  touch:
    type: MakeContact
    params: {detect_n: 3.0, speed_m_s: 0.0045, timeout_s: 5.0, residual: shared}
  # the tilt probe: the face turns at most 0.2 rad/s (a 0.04 rad lead), its far edge lands at
  # 3 mm/s; a face that settles on its edge is turned on with a 0.03 N m kick
  probe:
    type: ProbeTilt
    params: {timeout_s: 9.0, max_rot_lead_rad: 0.04, max_flat_height_m: 0.0008,
             edge_kick_nm: 0.03, follow_rotation: true, max_in_hand_turn_rad: 0.08,
             settle_on_means: true, max_depth_m: 0.003,
             landing_speed_m_s: 0.003, landing_ramp_s: 0.3, landing_flat_m: 0.0003}
  # centring over the detected entrance along the estimated axis, 0.8 mm above it
  center:
    type: CenterOverHole
    params: {height_m: 0.0008, tol_m: 0.0008, clearance_m: 0.0008, residual: shared}
  # the engage: lateral and yaw compliance, down to 4 mm into the bore; it runs on for up to
  # grace_s past its time-out while the peg is still dropping in
  engage:
    type: Engage
    params: {grace_s: 0.5, engage_depth_m: 0.004, max_pose_lead_m: 0.001, touch_n: 3.0,
             residual: shared}
  # the spiral over the detector's error region, for a peg that sits on the fixture top
  spiral:
    type: SpiralSearch
    params: {pitch_m: 0.0008, capture_pitch_frac: 0.8, max_radius_m: 0.004, drop_m: 0.0003,
             timeout_s: 8.0, residual: shared}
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
           params: {use: probe_site, timeout_s: 8.0}}
        - {type: MakeContact, name: TouchFixture,
           params: {use: touch}}
        - type: Choose
          name: ChooseStrategy
          params: {}
          children:
            - when: {ref: aligned}
              do: {type: Retract, name: StayEngaged, params: {lift_m: 0.0}}
            - when: {ref: flat_contact}
              do:
                type: Selector
                name: DirectOrProbe
                params: {memory: true}
                children:
                  - type: Sequence
                    name: DirectEngage
                    params: {memory: true}
                    children:
                      - {type: Retract, name: LiftDirect, params: {lift_m: 0.003}}
                      - {type: CenterOverHole, name: CenterDirect,
                         params: {use: center, timeout_s: 4.0}}
                      # when the peg sits on the fixture top instead (a detector error
                      # beyond the chamfer), spiral over the error region as the probing
                      # path does, then engage
                      - type: Selector
                        name: EngageDirectOrSearch
                        params: {memory: true}
                        children:
                          # comes down at 6 mm/s (a 1.2 mm lead) until the chamfer is
                          # touched: the unestimated in-hand tilt leaves the tip up to
                          # L sin(alpha) off the entrance, so the corner may land on the
                          # chamfer's slope, and the lead bounds that landing's impact;
                          # every engage runs on for up to grace_s past its time-out while
                          # the peg is still dropping in (a fallback's lift would pull a peg
                          # half in the bore out against its walls)
                          - {type: Engage, name: EngageDirect,
                             params: {use: engage, timeout_s: 1.5, max_pose_lead_m: 0.0012}}
                          - type: Sequence
                            name: SearchDirect
                            params: {memory: true}
                            children:
                              - {type: SpiralSearch, name: SpiralDirect,
                                 params: {use: spiral}}
                              - {type: Engage, name: EngageFoundDirect,
                                 params: {use: engage, timeout_s: 3.0}}
                  # fallback: re-estimate by probing at the site, then centre and engage;
                  # lifted first, since a direct engage that failed may have left the peg
                  # in the chamfer, and the free-space move back would drag it out sideways
                  - type: Sequence
                    name: Reprobe
                    params: {memory: true}
                    children:
                      - {type: Retract, name: LiftFromDirect, params: {lift_m: 0.006}}
                      - {type: Approach, name: ReturnToProbeSite,
                         params: {use: probe_site, timeout_s: 4.0}}
                      - {type: MakeContact, name: TouchAgain,
                         params: {use: touch}}
                      - {type: ProbeTilt, name: ProbeAgain,
                         params: {use: probe}}
                      - {type: Retract, name: LiftAgain, params: {lift_m: 0.006}}
                      - {type: CenterOverHole, name: CenterAgain,
                         params: {use: center, timeout_s: 4.0}}
                      - type: Selector
                        name: EngageOrSearchAgain
                        params: {memory: true}
                        children:
                          - {type: Engage, name: EngageAgain,
                             params: {use: engage, timeout_s: 3.0}}
                          - type: Sequence
                            name: SearchAgain
                            params: {memory: true}
                            children:
                              - {type: SpiralSearch, name: SpiralAgain,
                                 params: {use: spiral}}
                              - {type: Engage, name: EngageFoundAgain,
                                 params: {use: engage, timeout_s: 3.0}}
            - else:
                type: Sequence
                name: Search
                params: {memory: true}
                children:
                  # no residual while probing: exploration on Sigma mixes position control
                  # into the torque-nulling tilt axes, and a probe that is not torque-nulled
                  # does not settle (experiments/probe_residual/README.md)
                  - type: Selector
                    name: ProbeOrMirror
                    params: {memory: true}
                    children:
                      - {type: ProbeTilt, name: ProbeTilt,
                         params: {use: probe, pivot_margin_rad: 0.03}}
                      # a short or slender peg (atan(side / 2L) below the 0.2 rad the envelope
                      # allows) tilted in the grasp past that pivot tilt holds its whole face to
                      # one side of the tool axis, so torques about the nominal tip never null
                      # and the probe turned the face away from flat. Lift, lay the face flat
                      # for the mirrored tilt (the other sense, the middle of the tilts beyond
                      # the pivot) and probe again about that tip model's face centre
                      - type: Choose
                        name: MirrorIfTurnedAway
                        params: {}
                        children:
                          - when: {ref: turned_away}
                            do:
                              type: Sequence
                              name: ProbeMirrored
                              params: {memory: true}
                              children:
                                - {type: Retract, name: LiftFromProbe, params: {lift_m: 0.008}}
                                - {type: Approach, name: MirrorAtProbeSite,
                                   params: {use: probe_site, timeout_s: 4.0,
                                            mirror_tilt_rad: 0.2}}
                                - {type: MakeContact, name: TouchMirrored,
                                   params: {use: touch}}
                                - {type: ProbeTilt, name: ProbeMirroredTilt,
                                   params: {use: probe, pivot_margin_rad: 0.03,
                                            keep_tip_model: true}}
                  - {type: Retract, name: Lift, params: {lift_m: 0.003}}
                  - {type: CenterOverHole, name: CenterOverEntrance,
                     params: {use: center, timeout_s: 8.0}}
                  # engage where the detector says; when the peg sits on the fixture top
                  # instead (detector error beyond the chamfer), spiral over the error region
                  # ... and if even that fails (a tilt estimate that settled while the peg
                  # rocked), re-estimate: probe once more and engage
                  - type: Selector
                    name: EngageOrReprobe
                    params: {memory: true}
                    children:
                      - type: Selector
                        name: EngageOrSearch
                        params: {memory: true}
                        children:
                          - {type: Engage, name: EngageEntrance,
                             params: {use: engage, timeout_s: 1.0}}
                          - type: Sequence
                            name: SearchEntrance
                            params: {memory: true}
                            children:
                              - {type: SpiralSearch, name: SpiralSearch,
                                 params: {use: spiral}}
                              - {type: Engage, name: EngageFound,
                                 params: {use: engage, timeout_s: 3.0}}
                      - type: Sequence
                        name: ReprobeAfterSearch
                        params: {memory: true}
                        children:
                          - {type: Retract, name: LiftFromEntrance, params: {lift_m: 0.006}}
                          # a short-sided, long peg whose estimate lies inside its pivot tilt
                          # may have settled on the edge under the pivot, the twin of a tilt
                          # beyond it: probe again from that mirrored tilt
                          - {type: Approach, name: BackToProbeSite,
                             params: {use: probe_site, timeout_s: 4.0,
                                      mirror_tilt_rad: 0.2, mirror_estimate: true}}
                          - {type: MakeContact, name: TouchOnceMore,
                             params: {use: touch}}
                          - {type: ProbeTilt, name: ProbeOnceMore,
                             params: {use: probe, keep_tip_model: true}}
                          - {type: Retract, name: LiftOnceMore, params: {lift_m: 0.006}}
                          - {type: CenterOverHole, name: CenterOnceMore,
                             params: {use: center, timeout_s: 4.0}}
                          - {type: Engage, name: EngageOnceMore,
                             params: {use: engage, timeout_s: 3.0}}
