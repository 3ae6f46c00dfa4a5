"""Running one experiment: scenarios, force trajectories, the closed loop, metrics."""
