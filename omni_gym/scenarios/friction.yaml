description: >
  Unmodelled friction: gearbox Coulomb (0.05-0.15 N·m) and viscous friction at every wheel, and a
  slippery floor (roller-floor friction 0.5-0.8; the rollers model lets the wheels slip).
floor_friction: [0.5, 0.8]
wheel_friction: [0.05, 0.15]
wheel_viscous_friction: [0.0, 0.005]
