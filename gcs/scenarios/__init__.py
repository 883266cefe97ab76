"""Scenarios: the TOML files that name a formation (fleet, field constants, target, obstacles), the
paper's cases shipped beside this module, and generated ones."""
