"""Robot descriptions shipped with fapa: one folder per robot (parameters and model build inputs)."""
