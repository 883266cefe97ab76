"""A lightweight SITL: N quadrotors (paper section V) as MAVLink 2 autopilots over UDP.

- Physics, pure numpy/numba: :mod:`sitl_sim.quad_params` (Table I), :mod:`sitl_sim.model`
  (eq. 32-35), :mod:`sitl_sim.control` (backstepping, eq. 36-43), :mod:`sitl_sim.sim` (the fleet's
  integration).
- The vehicle's autopilot, no I/O: :mod:`sitl_sim.autopilot` (the PX4 and ArduCopter
  personalities, whose facts are :mod:`protocol.px4` and :mod:`protocol.ardupilot`),
  :mod:`sitl_sim.param_table` (its parameters), :mod:`sitl_sim.battery`.
- On the wire: :mod:`sitl_sim.endpoint` (one vehicle's link and dispatch), :mod:`sitl_sim.commands`,
  :mod:`sitl_sim.setpoints`, :mod:`sitl_sim.param_server`, :mod:`sitl_sim.streams` (what is due
  when), :mod:`sitl_sim.telemetry` (the messages), :mod:`sitl_sim.ftp`, :mod:`sitl_sim.links`.
- The fleet loop: :mod:`sitl_sim.fleet`, :mod:`sitl_sim.lockstep`; the command line: :mod:`sitl_sim.cli`.
"""
