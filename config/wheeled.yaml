# A ~4 t four-wheel tractor (MTZ-82 class, 2WD/4WD, 60 kW) plowing with a 3-body 35 cm
# mounted plow, right wheels in the open furrow. SI units; angles in rad. Read by
# `slip_node --ros-args --params-file config/wheeled.yaml` and `plow-slip --config`. Keyed `/**`
# (every node): a renamed or namespaced slip_node reads it too.
/**:
  ros__parameters:
    tractor:
      kind: wheeled
      mass: 4000.0            # [kg] operating mass with ballast (MTZ-82: 3.9-4.2 t)
      gauge: 1.4              # [m] rear track width set for plowing (MTZ-82: 1.4-1.8 m)
      cog_height: 1.0         # [m] centre of mass height (paper check: h = 1.0 m)
      drive: locked           # rear differential lock engaged while plowing
      cog:                    # C (centre of mass) in base_link [m]: 0, 0 when base_link
        x: 0.0                # is at C; base_link at the rear axle: +cog_to_rear_axle
        y: 0.0                # (then give odom and wrench_sensor.* in base_link)
    wheels:
      cog_to_front_axle: 1.55 # [m] wheelbase 2.45 m (MTZ-82), C ahead of the rear axle
      cog_to_rear_axle: 0.90  # [m]
      front_load_share: 0.367 # [1] = 0.90/2.45, consistent with the COG position
      contact_length: 0.30    # [m] patch length at the static load (15.5R38 on stubble)
      contact_width: 0.40     # [m] tyre section width
      contact_length_exponent: 0.5  # [1] a ~ sqrt(N): length ~ sqrt(deflection)
    soil:
      left:                   # unplowed stubble (firm), land side
        mu_x: 0.75            # [1] tyre on firm stubble (Wong, Theory of Ground Vehicles)
        mu_y: 0.75            # [1] symmetric tread: mu_my = mu_mx (paper §2)
        lambda_x: 0.12        # [1] soil crushing; gives ~9 % slip at full draft
        lambda_y: 0.03        # [1] tyre lateral compliance (cornering stiffness ~ mu/slip)
        rolling_resistance: 0.08      # [1] stubble (ASAE D497: 0.06-0.10)
        contact_length_factor: 1.0    # [1]
      right:                  # furrow bottom: moister, looser, smeared plough pan
        mu_x: 0.6             # [1]
        mu_y: 0.6             # [1]
        lambda_x: 0.15        # [1]
        lambda_y: 0.04        # [1]
        rolling_resistance: 0.12      # [1] loose soil (ASAE D497: 0.10-0.15)
        contact_length_factor: 1.15   # [1] sinks in deeper: longer patch (paper Fig. 3)
    field:
      furrow_side: right
      roll: 0.105             # [rad] 6 deg, right side down in the furrow (paper: 5-6 deg)
    hitch:
      x: -1.35                # [m] lower-link hitch point behind C (the wrench sensor)
      y: 0.0                  # [m]
    plow:
      beta: 0.349             # [rad] 20 deg (paper: 15-25 deg)
      landside_force: -1.0    # [N] negative: landside sized, R_o = P sin(beta) (paper §3)
      x: -2.6                 # [m] centre of resistance of the 3-body plow behind C
      y: -0.2                 # [m] right of C: the work width starts at the furrow wheel
    control:
      steering_angle: 0.0     # [rad]
      track_speed_ratio: 0.0  # [1] unused for wheels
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
    steering_joint: front_steering_joint
    use_imu_roll: false
    wrench_sensor:            # wrench sensor origin and yaw in base_link (= the hitch point)
      x: -1.35
      y: 0.0
      yaw: 0.0
      kind: full              # full (dynamometer: Fx, Fy, Tz) | draft_only (draft pins: Fx)
    feedforward: exact        # exact (k = 0 solved, docs/model.md §8) | first_order
    observer:
      time_constant: 0.0      # [s] residual observer of the model's error (0: off; field plant: 0.1, see README)
      drift_time_constant: 0.02  # [s] its drift angle (heading offset) part: the measured drift below 8 Hz, the model above
      relaxation_length: 0.7  # [m] tyre relaxation length: the observer lags the control by it / V
      actuator_model: true    # subtract the feed-forward as the actuator applies it (docs/model.md §8a)
    actuator:               # the steering actuator, command -> measured steering (tools/actuator_fit.py,
                            # fitted on steering steps of the field plant's valve: bench/identification.py)
      dead_time: 0.10         # [s]
      time_constant: 0.29     # [s] first-order lag (the valve's dead band and play make it slower than its 0.2 s)
      rate_limit: 0.52        # [rad/s]
    identification:         # online draft sensitivity (docs/model.md §8b); needs observer.time_constant > 0
      enabled: false
      time_constant: 1.0      # [s] slow part of the draft and the need; update period
      forgetting_time: 120.0  # [s] of plowing (nothing is forgotten with the plow out)
      offset_rate: 0.002      # [rad/sqrt(s)] random walk of the offset a (the soil moves it)
      min_draft: 2000.0       # [N] below: the plow is out, no update
      max_need_rate: 0.01     # [rad/s] steady control only
      excitation_time: 10.0   # [s] window of the draft's variance
      min_draft_std: 200.0    # [N] least excitation
      need_noise: 0.004       # [rad] std of one slow need sample
      offset_prior_std: 0.02  # [rad]
      slope_prior_std: 5.0e-06  # [rad/N] weak prior about the model's slope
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
