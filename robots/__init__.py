"""Robot descriptions shipped with fapa: one folder per robot (parameters, model inputs)."""
