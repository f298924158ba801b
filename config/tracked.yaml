# A ~6.6 t agricultural crawler (DT-75M class, 66 kW) with a 4-body 35 cm plow (PLN-4-35), the
# kind the paper studies: it runs on the unplowed land, both tracks on the same soil. SI units;
# angles in rad. Keyed `/**` (every node): a renamed or namespaced slip_node reads it too.
/**:
  ros__parameters:
    tractor:
      kind: tracked
      mass: 6600.0            # [kg] operating mass (DT-75M: 6.6 t)
      gauge: 1.33             # [m] track centre distance (DT-75M: 1.33 m)
      cog_height: 0.9         # [m]
      drive: locked           # both belts at one speed (uncontrolled, paper eq. 8)
      cog:                    # C (centre of mass) in base_link [m]: 0, 0 when base_link
        x: 0.0                # is at C; base_link at the rear axle: +cog_to_rear_axle
        y: 0.0                # (then give odom and wrench_sensor.* in base_link)
    track:
      length: 1.75            # [m] ground contact length (DT-75M: ~1.6-1.9 m)
      width: 0.39             # [m] shoe width (DT-75M: 390 mm)
      x_offset: 0.0           # [m] contact centre under C
    soil:
      left:
        mu_x: 0.8             # [1] grousers in stubble (Wong: 0.7-0.9)
        mu_y: 0.6             # [1] anisotropy: lower across the grousers' sliding direction
        lambda_x: 0.1         # [1] gives ~4 % slip at the plowing draft
        lambda_y: 0.0         # [1] grousers: rigid in the lateral direction (paper §2)
        rolling_resistance: 0.07      # [1] crawler on stubble (0.05-0.08)
        contact_length_factor: 1.0    # [1] unused for tracks
      right:
        mu_x: 0.8
        mu_y: 0.6
        lambda_x: 0.1
        lambda_y: 0.0
        rolling_resistance: 0.07
        contact_length_factor: 1.0
    field:
      furrow_side: right
      roll: 0.0               # [rad] the crawler runs on the level unplowed land
    hitch:
      x: -1.3                 # [m] drawbar/hitch point behind C (the wrench sensor)
      y: 0.0                  # [m]
    plow:
      beta: 0.349             # [rad] 20 deg
      landside_force: -1.0    # [N] negative: landside sized, R_o = P sin(beta)
      x: -3.0                 # [m] centre of resistance behind C
      y: -0.36                # [m] right of C: the 1.4 m work width begins at the furrow edge
    control:
      steering_angle: 0.0     # [rad] unused for tracks
      track_speed_ratio: 0.0  # [1]
    # -- slip_node's own parameters (plow_slip_ros.pipeline.processor.NODE_PARAMETER_SPECS) --
    cycle:
      source: wrench          # cycles on wrench messages (deterministic replay) | timer
      rate: 20.0              # [Hz] cycle rate (wrench-driven: at most this; timer: this)
    prediction:
      horizon: 30.0           # [m] predicted path length
      spacing: 0.5            # [m] pose spacing of the predicted path
    timeout:
      wrench: 0.5             # [s]
      odom: 0.1               # [s] 5 periods at 50 Hz
      imu: 0.05               # [s] 5 periods at 100 Hz
      joint_states: 0.1       # [s]
    filter:
      wrench_time_constant: 0.05    # [s] low-pass on the hitch wrench
      roll_time_constant: 0.5       # [s] low-pass on the IMU roll
      steering_time_constant: 0.0   # [s] low-pass on the measured steering (0: none; the residual observer wants no lag, see README)
      roll_rebuild_threshold: 0.005 # [rad] rebuild the model when the roll moves this much
    limits:
      curvature: 0.1          # [1/m] max |curvature correction|
      steering_angle: 0.35    # [rad] max |steering angle correction|
      curvature_rate: 0.05    # [1/(m s)]
      steering_angle_rate: 0.2  # [rad/s]
    failsoft:
      hold_time: 0.3          # [s] hold the last valid correction on a fault, then fade
      fade_time: 0.5          # [s] fade time where no rate limit applies
    frames:
      odom: odom
      base_link: base_link
      hitch: hitch            # expected frame of hitch/wrench
      imu: imu_link
    steering_joint: track_speed_ratio   # the crawler publishes its belt speed ratio as a joint
    use_imu_roll: false
    wrench_sensor:            # wrench sensor origin and yaw in base_link (= the hitch point)
      x: -1.3
      y: 0.0
      yaw: 0.0
      kind: full              # full (dynamometer: Fx, Fy, Tz) | draft_only (draft pins: Fx)
    feedforward: exact        # exact (k = 0 solved, docs/model.md §8) | first_order
    observer:
      time_constant: 0.0      # [s] residual observer of the model's error (0: off; field plant: 32, see README)
      drift_time_constant: 0.02  # [s] its drift angle (heading offset) part: the measured drift below 8 Hz, the model above
      relaxation_length: 0.0  # [m] no lag: a track's lateral force builds along its whole contact, not modelled
      actuator_model: true    # subtract the feed-forward as the actuator applies it (docs/model.md §8a)
    actuator:               # the steering actuator, command -> measured steering (tools/actuator_fit.py,
                            # fitted on steering steps of the field plant's valve: bench/identification.py)
      dead_time: 0.10         # [s]
      time_constant: 0.27     # [s] first-order lag (the valve's dead band and play make it slower than its 0.25 s)
      rate_limit: 0.51        # [1/s]
    identification:         # online draft sensitivity (docs/model.md §8b); needs observer.time_constant > 0
      enabled: false
      time_constant: 1.0      # [s] slow part of the draft and the need; update period
      forgetting_time: 120.0  # [s] of plowing (nothing is forgotten with the plow out)
      offset_rate: 0.002      # [1/sqrt(s)] random walk of the offset a (the soil moves it)
      min_draft: 2000.0       # [N] below: the plow is out, no update
      max_need_rate: 0.01     # [1/s] steady control only
      excitation_time: 10.0   # [s] window of the draft's variance
      min_draft_std: 200.0    # [N] least excitation
      need_noise: 0.004       # [1] std of one slow need sample
      offset_prior_std: 0.02  # [1]
      slope_prior_std: 5.0e-06  # [1/N] weak prior about the model's slope
      estimate_file: ''       # a saved per-field estimate to start from ('': the model's slope)
    visualization:
      rate: 10.0              # [Hz] max rate of ~/predicted_path and ~/markers
    adaptation:               # online estimate of the side difference (docs/model.md §10)
      enabled: true
      min_speed: 0.5          # [m/s] no update below
      max_steering_rate: 0.05 # [rad/s] update only while the steering is steady
      force_rate: 0.01        # [1/sqrt(s)] random walk of F_b/G: forgetting of changing soil
      moment_rate: 0.01       # [1/sqrt(s)] random walk of M_b/(G B/2)
      curvature_noise: 0.002  # [1/m] std of omega/V from RTK-INS odometry
      drift_noise: 0.004      # [rad] std of atan(v/u)
      gate: 16.0              # [1] max Mahalanobis distance^2 of an accepted innovation
      gate_persistence: 5.0   # [1] gated updates in a row that re-open the estimate
      max_bias: 0.5           # [1] bound on |F_b|/G and |M_b|/(G B/2)
