# ROS map_server map written by spraypath. Pixels: 0 occupied, 254 free; y = 0 is the
# image's bottom row. map_server ignores the spraypath_* keys (start/goal are cells [x, y]).
image: tunnel_default.pgm
mode: trinary
resolution: 0.2
origin: [0.0, 0.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.1
spraypath_name: tunnel:7
spraypath_start: [7, 36]
spraypath_goal: [192, 76]
spraypath_meta:
  generator:
    kind: tunnel
    seed: 7
    params:
      resolution: 0.2
      length_m: 40.0
      height_m: 20.0
      roadway_width_min_m: 4.0
      roadway_width_max_m: 6.0
      roadway_centre_y_m: 6.5
      meander_m: 1.0
      meander_wavelength_m: 24.0
      wall_wavelength_m: 8.0
      wall_roughness_m: 0.2
      roughness_wavelength_m: 1.2
      return_roadway: true
      return_centre_y_m: 15.5
      return_width_min_m: 4.0
      return_width_max_m: 5.0
      crosscut_spacing_m: 14.0
      crosscut_jitter_m: 1.5
      crosscut_width_min_m: 4.0
      crosscut_width_max_m: 5.0
      crosscut_meander_m: 0.3
      branch_count: 1
      equipment_count: 3
      equipment_length_min_m: 2.0
      equipment_length_max_m: 4.0
      equipment_depth_min_m: 1.0
      equipment_depth_max_m: 1.5
      rubble_count: 10
      rubble_radius_min_m: 0.15
      rubble_radius_max_m: 0.4
      rubble_wall_offset_m: 2.0
      end_margin_m: 1.5
      goal_in_return_roadway: true
      keepout_m: 2.5
      min_passage_m: 1.2
    spec: tunnel:7
  tunnel:
    main_centre_y_m: 6.5
    crosscuts_x_m: [13.396, 26.96]
    branches_x_m: [20.178]
    junctions_x_m:
    - [10.708, 15.78]
    - [24.68, 29.699]
    - [17.813, 22.818]
    equipment_boxes_m:
    - [36.844, 6.914, 39.244, 7.967]
    - [31.541, 3.164, 35.232, 4.547]
    - [5.727, 4.632, 9.091, 5.807]
    rubble_heaps: 10
    carved: false
