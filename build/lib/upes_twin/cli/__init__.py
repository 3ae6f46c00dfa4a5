"""The upes-twin command line and the scenario scripts' front end."""
