"""The plant: the MuJoCo model, the pneumatic drive train, the sensors, the air supply."""
