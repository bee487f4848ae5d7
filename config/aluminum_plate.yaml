# Experiment 2 of Wang et al. 2020 (section 5.2, Fig. 13/14): the UR10 touches an aluminium
# plate at 0.03 m/s and holds F_d = 50 N. Gains as published for the semi-active controller.
controller:
  mass: 10.0
  kp1: 1000.0
  kd: 10.0
  kp2: 10.0
  bf: 400.0
  lambda: 500000.0
  bv_max: .inf
  force_setpoint: 50.0
learning:
  method: lbfgs
  z0: [50.0, 0.0]
  delta1: 0.1
  delta2: 0.5
  epsilon: 1.0
trial:
  rate_hz: 100.0
  approach_speed: 0.03
  duration: 6.0
safety:
  max_force: 150.0
  max_speed: 0.25     # the contact transient of the published gains peaks near 0.2 m/s
  max_penetration: 0.02
robot:
  axis: [0.0, 0.0, -1.0]
  profile: cb3
  start_distance: 0.03
sensor:
  kind: udp
  rate_hz: 100.0
# The plate itself is far stiffer than anything else in the loop: what the controller sees is
# the series stiffness of plate, OptoForce HEX (an optical sensor with millimetre-scale
# deflection at its 200 N range, ~1e5 N/m) and the UR10's own joint and link compliance
# (~1e4..1e5 N/m at the TCP). The paper ran b_f = 1800 at 100 Hz with M = 10 and kp2 = 10,
# and that loop is only stable for an effective stiffness below about 1.6e4 N/m (see
# `semiactive check`): so the stiffness the paper's UR10 saw must have been of that order.
# We take 1e4 N/m (5 mm at 50 N) and 50 N s/m.
environment:
  model: kelvin-voigt
  stiffness: 10000.0
  damping: 50.0
  force_noise: 0.1
simulation:
  plant: speedl
