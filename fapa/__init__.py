"""fapa: Feasibility-Aware Plan Adaptation for humanoid gait generation."""
