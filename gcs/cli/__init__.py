"""The ``gcs`` command line: one module per subcommand; the only layer that parses argv and prints."""
