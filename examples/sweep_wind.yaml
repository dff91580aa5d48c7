# Operability envelope of the shipyard gantry in Kaimal turbulence (IEC-like TI = 0.15):
# 8 mean wind speeds x 10 turbulence seeds x 2 rope lengths = 160 runs of 60 s.
#   crane-pin sweep examples/sweep_wind.yaml -o results.csv
#   crane-pin envelope results.csv --tolerance 0.03 --weibull 2,7 -o envelope/
# Add controllers to the grid (controller: [none, mpc, lqr]) once mpc.make_controller exists.
name: wind_envelope
base:
  crane: shipyard_gantry
  duration: 60.0
  wind: "kaimal:{wind_speed}:ti={ti}:seed={seed}:duration=600"
  ti: 0.15
  controller: none
  metrics_after: 20.0
grid:
  wind_speed: [2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0]
  seed: {range: 10}
  rope.length: [15.0, 25.0]
envelope:
  tolerance: 0.03
  weibull: {k: 2.0, c: 7.0}
