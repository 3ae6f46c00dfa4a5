"""Running things: scenarios, force trajectories, the closed loop, metrics, batches, bench."""
