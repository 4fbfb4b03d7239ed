name: robot_following_sim
description: SIMULATED Robot-Following episodes (causalnav simulator, seed 20250101);
  not real SEAN TOGETHER data. Ratings come from the simulator's hidden rater model;
  see docs/simulator.md.
window_s: 8.0
rating_scale:
- 1
- 5
high_threshold: 4
frame: world
units: metres/radians
provenance:
  simulator:
    generator: causalnav.data.simulate.simulate_bundle
    library_version: 0.1.0
    seed: 20250101
    n_participants: 60
    samples_per_participant: 50
    scenes:
    - warehouse_a
    - warehouse_b
    - warehouse_c
    behaviour_counts:
      direct: 743
      hesitate: 410
      stop: 529
      rotate_away: 258
      spin: 201
      back_up: 240
      detour: 247
      oscillate: 372
    config:
      n_scenes: 3
      window_s: 8.0
      frame_rate_hz: 5.0
      substeps: 2
      map_resolution_m: 0.1
      shelf_length_m:
      - 20.5
      - 22.5
      shelf_width_m:
      - 4.8
      - 5.2
      aisle_width_m:
      - 4.5
      - 5.5
      cross_aisle_m:
      - 5.0
      - 8.0
      margin_m:
      - 5.0
      - 9.0
      shelf_rows:
      - 3
      - 4
      shelf_columns:
      - 1
      - 2
      wall_thickness_m: 0.3
      post_size_m: 0.5
      n_posts:
      - 3
      - 8
      n_wall_stubs:
      - 1
      - 3
      robot_max_speed_mps: 0.5
      robot_max_omega_rps: 1.5
      robot_max_accel_mps2: 1.0
      robot_max_alpha_rps2: 4.0
      robot_radius_m: 0.3
      heading_gain_per_s: 2.5
      arrive_radius_m: 0.3
      slow_radius_m: 1.0
      goal_clearance_m: 1.0
      start_clearance_m: 0.8
      start_goal_distance_m:
      - 2.5
      - 10.0
      start_aligned_prob: 0.6
      start_misalignment_sd_rad: 0.35
      behaviour_weights:
        direct: 0.24
        hesitate: 0.14
        stop: 0.18
        rotate_away: 0.09
        spin: 0.07
        back_up: 0.08
        detour: 0.08
        oscillate: 0.12
      cruise_speed_mps:
      - 0.35
      - 0.5
      follower_gap_m:
      - 1.0
      - 2.0
      follower_lag_s:
      - 0.4
      - 1.2
      follower_gain_per_s:
      - 0.8
      - 1.6
      follower_max_speed_mps:
      - 1.2
      - 1.6
      follower_noise_mps: 0.08
      follower_relaxation_s: 0.4
      follower_radius_m: 0.25
      follower_min_distance_m: 0.7
      agent_count_weights:
      - 0.25
      - 0.25
      - 0.2
      - 0.15
      - 0.15
      agent_spawn_radius_m:
      - 1.5
      - 7.0
      agent_desired_speed_mps: 1.3
      agent_speed_sd_mps: 0.15
      agent_standing_prob: 0.15
      agent_relaxation_s: 0.5
      agent_radius_m: 0.3
      agent_repulsion_mps2: 2.1
      agent_repulsion_range_m: 0.3
      agent_anisotropy: 0.5
      wall_repulsion_mps2: 5.0
      wall_repulsion_range_m: 0.2
      agent_max_speed_factor: 1.3
      agent_observation_radius_m: 7.2
    rater:
      competence:
        intercept: -0.45
        progress: 1.8
        alignment: 1.0
        spin: -1.2
        stop: -1.0
        pedestrians: -0.7
        walls: -0.6
        gap: -0.8
      intention:
        intercept: -0.6
        progress: 1.2
        alignment: 1.5
        spin: -1.5
        stop: -0.7
        pedestrians: -0.4
        walls: -0.3
        gap: -0.5
      surprise:
        intercept: -0.6
        progress: -0.3
        alignment: -0.6
        spin: 1.5
        stop: 0.8
        pedestrians: 0.8
        walls: 0.4
        gap: 0.0
      thresholds:
      - -1.5
      - -0.5
      - 0.5
      - 1.5
      noise_sd: 0.6
      noise_correlation: 0.3
      bias_sd: 0.4
      sensitivity_log_sd: 0.25
      reference_speed_mps: 0.5
      arrival_radius_m: 0.5
      stop_speed_mps: 0.05
      stop_omega_rps: 0.2
      spin_slack_rad: 0.7853981633974483
      personal_space_m: 1.2
      contact_distance_m: 0.5
      wall_comfort_m: 0.9
      wall_contact_m: 0.3
      gap_comfort_m: 1.8
      gap_scale_m: 1.0
