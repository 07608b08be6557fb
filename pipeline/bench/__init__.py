"""``make bench``: the MPC's backends (and a CasADi NMPC) timed side by side."""
