# The bundled files as they are: the analytic OJF ramp at the Eclipson's nominal tunnel speed
# (10.5 m/s), the plant files, the controller's original wind-tunnel gains, references where the
# zero-throttle excess updraft is within +-0.5 m/s. What `saos sweep` flies without --scenario.
description: >
  The bundled configuration: the analytic OJF ramp field at 10.5 m/s, the point-mass plant with
  its own polar, propeller drag, sensor noise and latency, and the original OJF gains shared by
  every preset; references where the zero-throttle excess updraft is within +-0.5 m/s.
changes: []
