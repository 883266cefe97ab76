"""The MAVLink flight: vehicles on their links, one adapter per autopilot family, health, lag, the formation flight, its log and replay."""
