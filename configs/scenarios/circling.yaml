# Where BASE circles: the paper's wind-tunnel procedure for showing circling, flown in our simulator
# (docs/circling.md has the factor study behind each change, and what it does to BASE and SAOS).
description: >
  The paper's flight procedure for circling in the simulator: the Eclipson at the tunnel speed
  measured in its flights, references preset in the zero-throttle feasible band, the aircraft
  positioned at the reference, and a propeller of the aircraft's class instead of the original's
  inner-loop thrust effectiveness. BASE circles around its reference (forward and down, back and
  up, throttle at the rear) instead of settling or leaving at once.
changes:
  - key: wind.ojf_ramp.speed_mps
    value: 9.2
    source: "paper §VI-A, the Eclipson's flight figure: nominal 10.5 m/s, measured 9.2 m/s"
  - key: sweep.region_excess_mps
    value: 0.1
    source: "paper §V-C: to induce circling, the references were preset near a feasible soaring region
      (here the map's white band, |excess updraft| <= 0.1 m/s)"
  - key: sweep.initial
    value: trim
    source: "paper §VI-A: the MAV was positioned at the reference before the controllers were compared"
  - key: plant.propulsion.thrust_max_n
    value: 7.9
    source: "static thrust of the aircraft's 8-inch propeller, T = C_T rho n^2 D^4 with C_T 0.10 at
      11 700 rpm (docs/circling.md); the original's 24 m/s^2 (17.2 N, thrust-to-weight 2.4) is its
      inner loop's effectiveness, not a measured thrust"
