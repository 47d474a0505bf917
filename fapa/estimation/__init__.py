"""State estimation from the robot's sensors: contacts, base, CoM."""
