"""erosion-mpc: set-erosion stochastic MPC with trajectory-level safety guarantees."""

__version__ = "0.1.0"
