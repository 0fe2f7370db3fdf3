# Named scenarios for `fusion-sim` (fusion_systems/scenario.py defines every
# field; an unknown key is an error). Units: metres, seconds, degrees where a
# key says `_deg`.
#
#   fusion-sim run --scenario_file scenarios/default.scenarios.yaml \
#       --scenario_name Default --out results/default
#
# Keys starting with "." are not scenarios: they hold YAML anchors that the
# scenarios below share with `<<: *name`.
#

# The scene, as Drake model directives: the table, the checkerboard and the
# hand-arm welded to the world, and the object. A scenario on another object
# lists the same first six directives and its own object model.
.scene:
  - &table { add_model: { name: table, file: "package://fusion_systems/table/table.sdf" } }
  - &table_weld { add_weld: { parent: world, child: "table::table", X_PC: { translation: [0.55, 0.0, 0.0] } } }
  - &board { add_model: { name: checkerboard, file: "package://fusion_systems/checkerboard/checkerboard.sdf" } }
  - &board_weld { add_weld: { parent: world, child: "checkerboard::checkerboard", X_PC: { translation: [0.45, -0.28, 0.0005] } } }
  - &hand_arm { add_model: { name: hand_arm, file: "package://fusion_systems/hand_arm/hand_arm.sdf" } }
  - &hand_arm_compliant { add_model: { name: hand_arm, file: "package://fusion_systems/hand_arm/hand_arm_compliant.sdf" } }
  - &hand_arm_weld { add_weld: { parent: world, child: "hand_arm::arm_base" } }
  - &can { add_model: { name: can, file: "package://fusion_systems/objects/can/can.sdf" } }

# The paper's experiment (Bimbo et al., Section V-B), shared by the rest: a
# 330 ml can on the table, a Kinect-like camera at 10 Hz whose checkerboard
# calibration is then spoiled by several centimetres, Nano17 fingertip
# sensors, the rectifier at 100 Hz.
.paper_experiment: &paper_experiment
  random_seed: 0
  simulation_duration: 20.0
  directives: [*table, *table_weld, *board, *board_weld, *hand_arm, *hand_arm_weld, *can]
  object:
    name: can
    X_WO:
      translation: [0.5, 0.0, 0.0]
      rotation: !Rpy { deg: [0.0, 0.0, 0.0] }
  calibration_error:
    translation_m: 0.03
    rotation_deg: 2.0
  rates:
    tactile_hz: 100.0
    camera_hz: 10.0

# The error sources a real robot has, one anchor each; `Default` merges them
# all, the `Ideal*` scenarios one at a time (benchmarks/reality_gap.py). The
# magnitudes are the cited constants of fusion_systems/contact_sensing
# (configs.py, noise.py) and of Bimbo et al.; none is tuned.
#
# The object model the camera acquired, from one view (the paper's): the
# can alone on the table 6 cm from where it will be grasped, turned 20 deg,
# seen through the robot's believed (miscalibrated) camera pose and the
# Kinect's depth noise.
.acquired_model: &acquired_model
  source: acquired
  views: 1
  X_WO_acquisition:
    translation: [0.55, -0.05, 0.0]
    rotation: !Rpy { deg: [0.0, 0.0, 20.0] }
# The same from four views (the camera carried around the object; the
# paper's future work: "a second 3D camera could provide ... a better object
# model").
.multi_view_model: &multi_view_model
  source: acquired
  views: 4
  X_WO_acquisition:
    translation: [0.55, -0.05, 0.0]
    rotation: !Rpy { deg: [0.0, 0.0, 20.0] }
.vision_acquired: &vision_acquired
  vision:
    model: *acquired_model
# The F/T sensors: ATI Nano17 calibration-matrix error (gain 1.5 %, coupling
# 1 % of full scale: ATI's +-2-3 % FS accuracy), strain-gauge bias (2 % of
# full scale, removed by the tare taken while the robot observes) and
# thermal drift (1/320 N a minute); the robot's model of each 10 g tip off
# by 5 % in mass and 1 mm in centre of mass.
.ft_calibration: &ft_calibration
  sensor_noise:
    fingertip:
      period: 0.01
      force_bias_std: 0.24
      torque_bias_std: 0.0024
      force_drift_rate: 0.000403
      torque_drift_rate: 2.017e-06
      gain_error_std: 0.015
      coupling_std: 0.01
  wrench_compensation:
    mass_error_fraction: 0.05
    com_error_std: 0.001
# The localiser's fingertip model: ISO 2768-m tolerances on the 19 mm tip,
# radius 0.1 mm and centre 0.2 mm off.
.fingertip_geometry: &fingertip_geometry
  contact_localiser: &tip_geometry_errors
    surface_radius_error: 0.0001
    surface_center_error: [0.0002, 0.0, 0.0]
# Compliant fingertips: hydroelastic rubber-like pads (hand_arm_compliant.sdf),
# so each tip touches over a patch and the sensor reads the patch's
# resultant, not one ideal point. The localiser models the pad's compression
# with the modulus the robot believes its pads have (PAD_MODULUS_BELIEF of
# contact_sensing/configs.py: the datasheet's Shore 30A at the soft end of
# its +-5 point tolerance, 20 % below the simulated pads' 593 kPa).
# The step is 1 ms. At 2 ms a trial costs half the CPU, but the touch chain
# reads the contacts worse: on the can sweep's seeds 0-4 the fused error
# over the hold grew on every seed, in W (median 4.24 -> 5.23 mm) and in the
# palm (3.25 -> 3.95 mm), while vision's hardly moved; 1 ms below 2 ms is
# kept (convergence below 1 ms is not measured).
.compliant_tips: &compliant_tips
  plant_config:
    time_step: 0.001
    contact_model: hydroelastic_with_fallback
    discrete_contact_approximation: lagged
  directives: [*table, *table_weld, *board, *board_weld, *hand_arm_compliant, *hand_arm_weld, *can]
  contact_localiser: &pad_belief
    pad_modulus: 494166.67
# Both of the localiser's tip-model errors, for the scenarios that merge the
# two anchors above (a YAML merge keeps one `contact_localiser` map).
.tip_model: &tip_model
  contact_localiser:
    <<: [*tip_geometry_errors, *pad_belief]
# Joint encoders (Dynamixel X: 4096 steps a turn; 0.1 deg of noise, DLR
# Hand II's joint sensors) and a kinematic model 0.5 mm RMS off at each joint
# and 0.3 deg off at each joint zero (Nubiola and Bonev 2013, after
# calibration; Mooring et al. 1991).
.kinematics: &kinematics
  joint_encoders:
    position_resolution: 0.001534
    position_noise_std: 0.001745
    velocity_noise_std: 0.01
  kinematic_error:
    link_position_error_std: 0.000289
    joint_offset_error_std: 0.005236
# The table's height as the robot believes it: found by touching the top
# with a fingertip through its kinematic model, so off by about that
# model's 0.5 mm.
.support_plane: &support_plane
  rectifier:
    support_z_W: 0.0005

# The oracle world of the first round: the estimators are handed the
# simulator's truth (the exact mesh's reference views as the model, ideal
# compensated sensors, true kinematics, rigid point contact, the exact
# table height). Every output names the model an oracle.
Ideal:
  <<: *paper_experiment
  vision:
    model: { source: reference_views }

# Ideal with one error source on (benchmarks/reality_gap.py).
IdealAcquiredModel:
  <<: *paper_experiment
  vision:
    model: *acquired_model
IdealMultiViewModel:
  <<: *paper_experiment
  vision:
    model: *multi_view_model
IdealFtCalibration:
  <<: [*paper_experiment, *ft_calibration]
  vision:
    model: { source: reference_views }
IdealFingertipGeometry:
  <<: [*paper_experiment, *fingertip_geometry]
  vision:
    model: { source: reference_views }
IdealCompliantTips:
  <<: [*paper_experiment, *compliant_tips]
  vision:
    model: { source: reference_views }
IdealKinematics:
  <<: [*paper_experiment, *kinematics]
  vision:
    model: { source: reference_views }
IdealSupportPlane:
  <<: [*paper_experiment, *support_plane]
  vision:
    model: { source: reference_views }

# Only the code's defaults (no calibration error, no sensor error, the
# model acquired from one view): the scenario smoke test.
Defaults: {}

# The paper's experiment as a real robot meets it: the camera off by 3 cm
# and 2 degrees, the model the camera acquired from one view, every error
# source of the touch chain and the kinematics on; touch corrects the
# estimate and the can is placed upright at the target.
Default:
  <<: [*paper_experiment, *vision_acquired, *ft_calibration, *compliant_tips, *tip_model, *kinematics, *support_plane]

# Default with the arm calibrated first: the checkerboard, mounted on the
# hand, is seen from the camera in 40 arm configurations; the fit of the
# encoders' angles and the board's corners corrects the robot's model's
# joint zeros (fusion_systems/grasping/arm_calibration.py). The link-length
# errors stay in the model; the camera's injected 3 cm / 2 deg error is
# what its pose carries after the calibration.
ArmCalibrated:
  <<: [*paper_experiment, *vision_acquired, *ft_calibration, *compliant_tips, *tip_model, *kinematics, *support_plane]
  arm_calibration:
    enabled: true

# Default with active touch (beyond the paper): the can's pinch hardly
# sees the slide along the approach, so the middle finger first probes the
# can's near side, the approach is planned from where it touched, and the
# rectifier takes that contact in. The probe takes about 4 s more.
Probe:
  <<: [*paper_experiment, *vision_acquired, *ft_calibration, *compliant_tips, *tip_model, *kinematics, *support_plane]
  simulation_duration: 25.0
  controller:
    probe_finger: middle

# The same trial with the rectifier off: the grasp and the placement use the
# (held) vision estimate alone.
VisionOnly:
  <<: [*paper_experiment, *vision_acquired, *ft_calibration, *compliant_tips, *tip_model, *kinematics]
  rectifier:
    enabled: false
    support_z_W: 0.0005

# The sweep's trials, on Default (every error source on): 2-5 cm and 0-2
# degrees of calibration error and the can anywhere in a 6 x 6 cm square,
# turned about its axis by up to 30 degrees either way, drawn from each
# trial's seed (`fusion-sim sweep` sets random_seed per trial). The
# single-view model has seen one side of the can (20 degrees from the
# middle of this range); recognition needs that side in view.
Sweep:
  <<: [*paper_experiment, *vision_acquired, *ft_calibration, *compliant_tips, *tip_model, *kinematics, *support_plane]
  object:
    name: can
    X_WO:
      translation: !UniformVector { min: [0.47, -0.03, 0.0], max: [0.53, 0.03, 0.0] }
      rotation: !Rpy
        deg: !UniformVector { min: [0.0, 0.0, -30.0], max: [0.0, 0.0, 30.0] }
  calibration_error:
    translation_range_m: [0.02, 0.05]
    rotation_range_deg: [0.0, 2.0]

# Every top-level option set at least once (the scenario smoke test).
OneOfEverything:
  <<: *paper_experiment
  random_seed: 7
  simulation_duration: 3.0
  simulator_config:
    target_realtime_rate: 0.0
    publish_every_time_step: false
  plant_config:
    time_step: 0.001
    discrete_contact_approximation: sap
  cameras:
    camera0:
      fps: 10.0
      background: { rgba: [0.5, 0.6, 0.7, 1.0] }
  visualization:
    publish_period: 0.05
    publish_contacts: true
  object:
    name: can
    X_WO:
      translation: !UniformVector { min: [0.49, -0.01, 0.0], max: [0.51, 0.01, 0.0] }
      rotation: !Rpy { deg: [0.0, 0.0, 30.0] }
  calibration_error:
    translation_m: 0.02
    rotation_deg: 1.0
    translation_range_m: [0.02, 0.04]
    rotation_range_deg: [0.5, 1.5]
  sensor_noise:
    fingertip:
      force_bias_std: 0.01
      force_drift_rate: 0.001
      gain_error_std: 0.01
      coupling_std: 0.005
    depth:
      axial_sigma_coefficient: 0.002
      edge_dropout_probability: 0.5
    colour:
      snr_max_db: 37.0
      blur_sigma_px: 0.6
  wrench_compensation:
    mass_error_fraction: 0.05
    com_error_std: 0.001
  joint_encoders:
    position_resolution: 0.001534
    position_noise_std: 0.001
  kinematic_error:
    link_position_error_std: 0.0002
    joint_offset_error_std: 0.003
  contact_localiser:
    min_force: 0.3
    friction_coefficient: 0.9
    surface_radius_error: 0.0001
    surface_center_error: [0.0002, 0.0, 0.0]
  rates:
    tactile_hz: 50.0
    camera_hz: 5.0
  rectifier:
    enabled: true
    method: paper
    support_plane: false
    support_z_W: 0.0005
    vision_prior: false
    options:
      tolerance: 0.002
      max_iterations: 50
  vision:
    camera: camera0
    open_phases: [observe]
    recognition:
      method: combined
      ratio: 0.85
      ransac_iterations: 800
      fpfh:
        ransac_iterations: 1500
    model:
      source: acquired
      views: 2
      X_WO_acquisition:
        translation: [0.52, -0.02, 0.0]
        rotation: !Rpy { deg: [0.0, 0.0, 15.0] }
    calibration_sigma_m: 0.03
    calibration_sigma_rad: 0.03
  controller:
    grip_force: 5.0
    max_retries: 2
  success:
    max_tilt_deg: 10.0
    max_distance_m: 0.01
  # Set but off, so that the smoke test's trial is the one without them.
  tracking:
    enabled: false
    motion_sigma_m: 0.002
    contact_hz: 10.0
    tracker: { min_points: 30 }
    slip: { cone_fraction: 0.9 }
  disturbance:
    enabled: false
    phase: lift
    force_W: [1.0, 0.0, 0.0]

# YCB objects (scans shipped in models/ycb): Default on a scanned object.
YcbSoupCan:
  <<: [*paper_experiment, *vision_acquired, *ft_calibration, *compliant_tips, *tip_model, *kinematics, *support_plane]
  directives: [*table, *table_weld, *board, *board_weld, *hand_arm_compliant, *hand_arm_weld,
               { add_model: { name: 005_tomato_soup_can, file: "package://fusion_systems/objects/005_tomato_soup_can/005_tomato_soup_can.sdf" } }]
  object:
    name: 005_tomato_soup_can
    X_WO:
      translation: [0.5, 0.0, 0.0]
      rotation: !Rpy { deg: [0.0, 0.0, 0.0] }

YcbPottedMeatCan:
  <<: [*paper_experiment, *vision_acquired, *ft_calibration, *compliant_tips, *tip_model, *kinematics, *support_plane]
  directives: [*table, *table_weld, *board, *board_weld, *hand_arm_compliant, *hand_arm_weld,
               { add_model: { name: 010_potted_meat_can, file: "package://fusion_systems/objects/010_potted_meat_can/010_potted_meat_can.sdf" } }]
  object:
    name: 010_potted_meat_can
    X_WO:
      translation: [0.5, 0.0, 0.0]
      rotation: !Rpy { deg: [0.0, 0.0, 90.0] }
  vision:
    model:
      source: acquired
      X_WO_acquisition:
        translation: [0.55, -0.05, 0.0]
        rotation: !Rpy { deg: [0.0, 0.0, 110.0] }

# Tracking through manipulation (issue 11): Default with the camera on in
# every phase, the ICP tracker between recognitions and the fusion filter
# (fusion_systems/tracking). The rectifier still drives the controller
# (`tracking: {drives_controller: true}` hands it to the filter).
.tracking_on: &tracking_on
  tracking:
    enabled: true

# During transport a push at the can's top (10 N sideways in W for 0.15 s)
# moves it in the grasp, as a person bumping the carried can. Measured
# when it was written: 5-8 N moved it by less than 0.5 mm, 12 N (and a
# twist of 1 N m about its axis, over the tips' torsional grip of about 0.6
# N m) knocked it out of the hand. Re-measured on the station as it is
# now: 15 N moved it 15 mm and 12 deg in the hand on seeds 0 and 1 and
# knocked it out on seed 2; 20, 25 and 40 N knocked it out on seed 0
# (README, "Placing from the latest estimate").
Push:
  <<: [*paper_experiment, *vision_acquired, *ft_calibration, *compliant_tips, *tip_model, *kinematics, *support_plane, *tracking_on]
  disturbance:
    enabled: true
    phase: transport
    start_after: 0.5
    duration: 0.15
    force_W: [0.0, 10.0, 0.0]
    p_BoBq_B: [0.0, 0.0, 0.11]

# A heavier (0.6 kg) and slipperier (mu 0.3 / 0.25) can slides in the
# grasp when lifted.
Slip:
  <<: [*paper_experiment, *vision_acquired, *ft_calibration, *compliant_tips, *tip_model, *kinematics, *support_plane, *tracking_on]
  directives: [*table, *table_weld, *board, *board_weld, *hand_arm_compliant, *hand_arm_weld,
               { add_model: { name: can, file: "package://fusion_systems/objects/can/can_slippery.sdf" } }]

# The in-hand re-grasp: once the can is lifted, the index, middle and ring
# fingers let go and close on it again one at a time (the thumb and two
# fingers hold it meanwhile), so the contacts change while it is held; the
# camera, the tracker and the filter follow it through.
Regrip:
  <<: [*paper_experiment, *vision_acquired, *ft_calibration, *compliant_tips, *tip_model, *kinematics, *support_plane, *tracking_on]
  controller:
    regrip_fingers: [index, middle, ring]

# Default with a second Kinect-like camera on the other side of the table
# (the paper's future work: "a second 3D camera"), looking at the object
# and the checkerboard from (0.92, 0, 0.55) towards (0.5, -0.1, 0.03). It is
# calibrated from the checkerboard with its own injected error (3 cm and
# 2 degrees, another direction), adds its view to the acquired model, and
# the vision estimator fuses the poses recognised in both images by their
# covariances.
DefaultTwoCameras:
  <<: [*paper_experiment, *vision_acquired, *ft_calibration, *compliant_tips, *tip_model, *kinematics, *support_plane]
  cameras:
    camera1:
      name: camera1
      width: 640
      height: 480
      focal: { x: 589.3666835307065, y: 589.3666835307065 }
      clipping_near: 0.05
      clipping_far: 10.0
      z_near: 0.2
      z_far: 5.0
      X_PB:
        base_frame: world
        translation: [0.92, 0.0, 0.55]
        rotation: !Rpy { deg: [-140.29815119211352, 0.0, 103.3924977537511] }
      renderer_name: vtk
      renderer_class: RenderEngineVtk
      fps: 10.0
      rgb: true
      depth: true
      label: true
  vision:
    model: *acquired_model
    more_cameras: [camera1]
