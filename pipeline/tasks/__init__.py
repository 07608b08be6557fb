"""What a run does: the tube comparison, the closed-loop run, sweep gathering, the job store."""
