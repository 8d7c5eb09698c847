# Parameters of the paper's example robot (Staicu & Craifaleanu 2017), SI units.
# A ROS 2 params file: `ros2 run hybrid_robot_dynamics inverse_dynamics_node --ros-args
# --params-file <this file>`; the library and `simulate --params` read it too.
# Floats are written with a decimal point; an integer for a double is accepted as the equal
# double by this package, but other ROS 2 tools may refuse it.
/**:
  ros__parameters:
    geometry:
      base_radius: 0.6              # R, m
      platform_radius: 0.2          # r, m
      module_height: 0.8            # h, m
      joint_offset_angle: 0.5235987755982988  # nu = pi/6, rad
      cylinder_length: 1.0          # l2, m
      piston_length: 0.6            # l3, m
      lower_first_axis: vertical    # "vertical" (paper; needs the yaw lock) or "tangential"
    inertia:
      reference: joint              # "joint" (about S1 / S3, the paper's reading) or "com"
      cross_mass: 0.0               # m1, kg
      cross_diagonal: [0.0, 0.0, 0.0]          # J1 in [e_h, n, z], kg m^2
      cylinder_mass: 1.0            # m2, kg
      cylinder_diagonal: [0.01, 0.325, 0.325]  # J2 in [u, n, u x n], kg m^2
      piston_mass: 0.75             # m3, kg
      piston_diagonal: [0.325, 0.325, 0.01]    # J3 in [n, u x n, u], kg m^2
      lower_platform_mass: 5.0      # kg
      upper_platform_mass: 5.0      # kg
      upper_platform_diagonal: [0.6, 0.6, 1.2] # Jp about H in the platform frame, kg m^2
      upper_platform_products: [0.0, 0.0, 0.0] # [Jxy, Jxz, Jyz] about H (tensor entries), kg m^2
      upper_platform_com: [0.0, 0.0, 0.0]      # mass centre relative to H, platform frame, m
    gravity: [0.0, 0.0, -9.81]      # m/s^2, base frame
    limits:                         # one value shared by all legs, or six (A..F)
      stroke_min: [0.0]             # m; 0: no bound beyond the cylinder
      stroke_max: [0.0]             # m; 0: no bound beyond the cylinder
      max_speed: [0.0]              # m/s; 0: no limit
      max_force: [0.0]              # N; 0: no limit
      min_singular_value: 0.0       # normalised J_lambda margin; 0: none
