# Defaults of the planner: used by `hand-arm-plan plan`, the Python API
# (PlannerConfig.from_yaml) and the ROS node (ros2 run hand_arm_planning planner_node
# --ros-args --params-file config/planner.yaml). Units: m, rad, s.
# Every key, its type, default and range is declared once in
# hand_arm_planning/method/parameters.py; a test checks that this file's values are those
# defaults, and loading it rejects an unknown key or a value out of range (naming the key).
# Every planner key can be overridden per request. The section key /**/hand_arm_planner
# matches the node in any namespace; a /<ns>/hand_arm_planner section applies only to the
# node in <ns> and wins over it (PlannerConfig.from_yaml(path, node_name, namespace)).
# The keys are the node's flat ROS names, grouped by the schema's sections (the '# ---' lines);
# config/planner_sections.yaml holds the same defaults in sections, as the Python API reads them.
/**/hand_arm_planner:
  ros__parameters:
    # --- roadmap: the paper's roadmap: sampling, neighbours, the local planner, the search and its smoothing
    cloudsize: 3              # finger samples per palm sample (paper: 3)
    sample_batch: 16          # palm samples (with their finger clouds) drawn and checked in one batch
    finger_pool: 16384        # valid finger postures kept per process (hand/posture_pool.py; 0: fresh draws)
    k_neighbors: 10           # K of ConnectSample (Kautham's default for the paper's problem)
    max_time: 10.0            # s; failure (timeout) after this (paper: 300)
    resolution: 0.005         # m; no collision primitive moves more than this between checks
    max_joint_step: 0.2       # rad; an arm joint jumping more between checks invalidates an edge
    rho_x: [0.05, 0.20]       # m; palm cube half-size rho_x = rho_x[0] + k rho_x[1] (paper: 5 + 20k cm)
    rho_alpha: [0.7853981633974483, 0.7853981633974483]  # rad; pi/4 + k pi/4
    goal_sample_fraction: 0.5 # share of palm samples drawn around the goal (k = 0)
    endpoint_probability: 0.5 # chance of also trying the start and goal as neighbours
    hand_weight: 0.5          # weight of the hand joints in the joint-space distance
    subspace_tolerance: 1.0e-6  # rad; a goal posture farther from the PMD subspace is "off" it
    smoothing: true
    constrained: true         # the palm constraint (false: the unconstrained baseline)
    use_pmd: true             # PMD fingers (false: uniform in the hand joints' limits)
    pmd_file: ""              # "": the robot file's pmd_file; relative paths: to the package's share directory
    planner: prm              # prm (the paper's roadmap) | rrt_connect (two trees on the same chart)
    lazy: true                # prm: certify only the candidate path's edges (false: the paper's eager PRM, Table II)
    defer_interpolation: true   # lazy prm: interpolate an edge only when a candidate path needs it
    lazy_cycles: true         # lazy prm: join all K neighbours, also in the node's own component
    lazy_edge_order: longest  # lazy prm: certify the candidate path's edges longest | shortest | goal_first first
    defer_smoothing: true     # lazy: smoothing shortcuts interpolated/certified only when used
    same_branch_neighbors: true  # prm: neighbours only on the same arm IK branch
    goal_branch_only: false   # constrained samples take the goal's arm IK branch
    goal_neighbors: 0         # > k_neighbors: a new node among the goal's this many nearest also tries the goal
    restart_after: 1.0        # s; prm: a roadmap without a path after this long is built anew (then 2x as long; 0: never)
    reuse_roadmap: true       # lazy prm: keep the reach's roadmap between plans (same constraint, margins, parameters)
    roadmap_max_nodes: 5000   # reuse_roadmap: the kept roadmap's nodes at most (the oldest dropped first)
    rrt_range: 1.0            # rrt_connect: the longest step (weighted joint-space distance)
    seed: 0
    # --- margins: the safety margins, the target object and P_W
    padding: 0.005            # m; safety margin to every obstacle along the whole path (docs/safety.md)
    target_padding: 0.0       # m; the hand's margin to the target object (the goal may be closer)
    target_object: ''         # obstacle being grasped; '' = the scene's target_object, else the one the goal hand grasps
    # target_point: [x, y, z]  # m, P_W in the world frame; not set: the scene's, else 0.14 m along the goal's x_p
    min_target_distance: 0.05 # m; palm origins closer to P_W are rejected
    # --- pocket: the way out of a goal in a pocket (method/pocket.py)
    pocket_threshold: 0.01    # (0: off) a goal where fewer box-finger samples around its palm are valid is in a pocket
    pocket_radius: 0.04       # m; the pocket test's palm cube half-size; the exit is at least this far out
    pocket_step: 0.03         # m; a slide's step out of a pocket (palm, roll and fingers together)
    pocket_time_share: 0.5    # the longest share of the time left for the slides out of a pocket
    # --- approach: the approach along the line of sight (method/approach.py)
    approach_distance: 0.0    # m; plan to a pre-grasp this far back along the line of sight, then straight in
    pregrasp_open: 0.5        # default pre-grasp: the preshape this share of the way to the PMD box's open end
    approach_finger_share: 0.5  # the fingers close during this last share of the approach
    # --- grasp: the close and the lift of a pick (method/pick.py), grasps generated for an object (method/grasps.py)
    close: false              # pick: close the fingers on the target object, attach it and lift it
    contact_tolerance: 0.001  # m; close: a finger touches within this distance (never in contact)
    lift_distance: 0.1        # m; close: the straight lift with the object attached
    lift_direction: [0.0, 0.0, 1.0]  # close: the lift's direction (world frame)
    # grasp_posture: [13 hand joint values]  # rad; close: straight to these; not set: the PMD box's closing end
    grasp_friction: 0.5       # an object goal: the contacts' friction coefficient of the grasp quality
    grasp_count: 10           # an object goal: the best this many generated grasps are tried
    # --- place: the carry and the put-down of a place (method/place.py)
    # place_pose: [x, y, z, qx, qy, qz, qw]  # close: carry the object there, put it down, release, retreat
    carry_constrained: false  # place: keep the line-of-sight constraint while carrying
    # --- timing: the node's timing of a plan for the controller
    velocity_scaling: 1.0     # (0, 1], times the URDF velocity limits
    acceleration_scaling: 1.0 # (0, 1], times the default acceleration limits
    max_jerk: 0.0             # rad/s^3, every joint; 0 = no jerk limit
    # --- node: the node's robot, start, outputs and viewer
    robot_file: ''            # '' = the scene's robot, else the installed config/robots/tx90_sah.yaml (read-only)
    urdf: ''                  # '' = the robot file's urdf (read-only)
    scene: ''                 # '' = the installed config/scenes/two_cans.yaml (read-only)
    collision_config: ''      # '' = the robot file's allowed_pairs (read-only)
    roadmap_file: ''          # a static cell's roadmap, loaded at start-up, saved after each plan (read-only)
    start_configuration: start  # scene configuration used until joint_states arrive
    plan_on_goal: true        # every ~/grasp_goal starts a plan
    joint_states_timeout: 1.0 # s; older joint_states are stale (0 = never)
    publish_markers: true
    publish_robot_description: true  # false when robot_state_publisher publishes the URDF (read-only)
    frame_id: world
    viewer_port: 0            # a 3-D page of the live state in the browser on this port (0 = off; read-only)
    viewer_host: 127.0.0.1    # the viewer's address (0.0.0.0: every interface; read-only)
    viewer_lighting: environment  # plain: the default lights alone, for a browser without a GPU (read-only)
