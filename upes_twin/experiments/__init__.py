"""Many runs and what they show: batches, the paper's tables reproduced, muscle effort, the worn
tank, the bench."""
