"""The MAVLink layer shared by the SITL fleet and the ground station.

The dialect is chosen once, in :mod:`protocol.dialect`, which every module that speaks MAVLink
imports. The package itself imports nothing, so the command lines can use its light modules
(:mod:`protocol.defaults`, :mod:`protocol.cli_types`) without loading pymavlink.

- :mod:`protocol.connection`: ``udpin:``/``udpout:``/``tcp:``/``tcpin:`` connection strings.
- :mod:`protocol.link`: asyncio endpoints; :mod:`protocol.link_stats` their counters.
- :mod:`protocol.commands`, :mod:`protocol.param_protocol`: command and parameter protocols.
- :mod:`protocol.modes`: PX4 and ArduCopter flight modes.
- :mod:`protocol.px4`, :mod:`protocol.ardupilot`: each family's facts (:mod:`protocol.autopilot_family`),
  which the SITL's personalities and the ground station's adapters both rely on.
- :mod:`protocol.frames`: every frame and unit conversion (ENU <-> NED, yaw, attitude, geodetic <-> local,
  degE7), type_mask bits.
"""
