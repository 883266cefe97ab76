"""Offline runs: the formation law and the vehicle models in one process, no MAVLink."""
