"""Viewing: runs recorded and streamed to Rerun, the device in 3D, recordings read back."""
