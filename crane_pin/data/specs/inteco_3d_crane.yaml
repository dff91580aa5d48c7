# INTECO 3DCrane laboratory stand (physics.md §1.5, Rebane / TalTech parameters).
# x: the moving rail (m_s = 2.2 kg), y: the cart on it (m_w = 1.155 kg), payload m_c = 1.0 kg.
name: inteco_3d_crane
height: 1.2
span: 0.8
gantry: {mass: 2.2, lower: -0.30, upper: 0.30, force_limit: 34.0, speed_limit: 0.3,
         viscous: 100.0, coulomb: 5.0}
trolley: {mass: 1.155, lower: -0.35, upper: 0.35, force_limit: 34.0, speed_limit: 0.3,
          viscous: 82.0, coulomb: 7.5}
rope: {length: 0.5, n_links: 1, mass_per_length: 0.0, diameter: 0.0, drag_coefficient: 1.2,
       pivot_damping: 0.0, swing_limit: 0.785}
hoist: {min_length: 0.16, max_length: 0.98, force_limit: 34.0, speed_limit: 0.3,
        viscous: 75.0, coulomb: 10.0}
hook: {mass: 1.0, size: [0.05, 0.05, 0.05], cda: 0.003, point_mass: true}
