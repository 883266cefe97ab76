"""What a person sees of a flight: the live dashboard and status lines, the end-of-run summary."""
