"""Generators of the project's documents that no benchmark or flight writes (``python -m tools.<name>``)."""
