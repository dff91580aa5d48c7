# shipyard_gantry with the 20 t block on 2 parallel ropes (physics.md §5): same crane otherwise.
# Each rope carries 1/2 of the load, so it has 1/2 of the single rope's steel (mass per metre) and
# 1/sqrt(2) of its diameter; pivot_damping is the block's total, shared by the ropes. The wind's
# centre of pressure sits 0.5 m off the block's centre of mass (an asymmetric load), so wind twists it.
name: shipyard_gantry_2rope
height: 50.0
span: 60.0
gantry: {mass: 400000.0, lower: -100.0, upper: 100.0, force_limit: 100000.0, speed_limit: 0.67,
         viscous: 5000.0, coulomb: 5000.0}
trolley: {mass: 60000.0, lower: -25.0, upper: 25.0, force_limit: 25000.0, speed_limit: 0.6,
          viscous: 1000.0, coulomb: 1000.0}
rope: {length: 25.0, n_links: 1, mass_per_length: 25.0, diameter: 0.14, drag_coefficient: 1.2,
       pivot_damping: 50000.0, internal_damping: 0.0, swing_limit: 1.2}
hook: {mass: 20000.0, size: [3.0, 3.0, 2.0], cda: 60.0, point_mass: false}
ropes: {count: 2, top_spread: [2.0, 0.0], block_spread: [2.0, 0.0], wind_eccentricity: [0.5, 0.0]}
