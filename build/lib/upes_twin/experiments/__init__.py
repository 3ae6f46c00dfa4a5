"""The paper's experiments beyond one run: its tables reproduced, muscle effort, the worn tank."""
