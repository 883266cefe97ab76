"""The MAVLink layer shared by the SITL fleet and the ground station.

The dialect is chosen once, in :mod:`protocol.dialect`, which every module that speaks MAVLink
imports. The package itself imports nothing, so the command lines can use its light modules
(:mod:`protocol.defaults`, :mod:`protocol.cli_types`) without loading pymavlink.

- :mod:`protocol.connection`: ``udpin:``/``udpout:``/``tcp:``/``tcpin:`` connection strings.
- :mod:`protocol.link`: asyncio endpoints; :mod:`protocol.link_stats` their counters.
- :mod:`protocol.commands`, :mod:`protocol.params`: command and parameter protocols.
- :mod:`protocol.modes`: PX4 and ArduCopter flight modes.
- :mod:`protocol.frames`: ENU <-> NED, geodetic <-> local, type_mask bits.
"""
