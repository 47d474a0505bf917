"""Contact state of the soles from the ankle force/torque sensors (hysteresis on the force)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class ContactDetector:
    """A sole is in contact once its normal force exceeds ``on``, until it drops below ``off``.

    Attributes:
        on: normal force that starts a contact [N].
        off: normal force that ends it [N] (< ``on``).
        state: current (left, right) contact flags.
    """

    on: float
    off: float
    state: list[bool] = field(default_factory=lambda: [True, True])

    def update(self, normal: np.ndarray) -> tuple[bool, bool]:
        """The contact flags for the sole normal forces (left, right) [N]."""
        for i in range(2):
            if self.state[i] and normal[i] < self.off:
                self.state[i] = False
            elif not self.state[i] and normal[i] > self.on:
                self.state[i] = True
        return self.state[0], self.state[1]
