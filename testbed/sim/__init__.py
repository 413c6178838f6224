"""The truth: JSBSim airframes under their autopilots, wind, turbulence and sensors."""
