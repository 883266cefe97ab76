"""A lightweight SITL: N quadrotors (paper section V) as MAVLink 2 autopilots over UDP."""
