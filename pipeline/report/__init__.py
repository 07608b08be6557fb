"""Reports from result tables: figures, plots, the claims table, the soundness comparison and
the Lipschitz table."""
