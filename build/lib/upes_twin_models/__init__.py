"""The MJCF models of the UPES, shipped inside the installed package as upes_twin_models."""
