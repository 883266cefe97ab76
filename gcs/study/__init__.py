"""Studies: many offline flights of scenario variants, on local processes or a Dask cluster (``gcs sweep``)."""
