"""The wearer: anthropometry, the posture held during the force tests, the lift, muscles and EMG."""
