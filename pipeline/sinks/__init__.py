"""Output formats. Only these modules know Parquet (and, later, Rerun)."""
