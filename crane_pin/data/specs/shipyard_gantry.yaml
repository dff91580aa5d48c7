# Full-scale shipyard gantry (Goliath type, physics.md §2.1): 60 m span, 50 m high, 25 m rope,
# 20 t ship block with a large wind area (10 m x 5 m side, C_D 1.2 -> C_D·A = 60 m²), where wind
# matters most (§2.3). Pendulum period 2π·sqrt(25/9.81) = 10.0 s.
name: shipyard_gantry
height: 50.0
span: 60.0
gantry: {mass: 400000.0, lower: -100.0, upper: 100.0, force_limit: 100000.0, speed_limit: 0.67,
         viscous: 5000.0, coulomb: 5000.0}
trolley: {mass: 60000.0, lower: -25.0, upper: 25.0, force_limit: 25000.0, speed_limit: 0.6,
          viscous: 1000.0, coulomb: 1000.0}
rope: {length: 25.0, n_links: 1, mass_per_length: 50.0, diameter: 0.2, drag_coefficient: 1.2,
       pivot_damping: 50000.0, internal_damping: 0.0, swing_limit: 1.2}
hook: {mass: 20000.0, size: [3.0, 3.0, 2.0], cda: 60.0, point_mass: false}
