"""Physical constants shared by every stage (SI units)."""

import numpy as np

# Standard gravity (m/s²). The world frame is z-up (ENU), so gravity is (0, 0, -g) and an IMU at
# rest measures a specific force of (0, 0, +g) rotated into its body frame.
STANDARD_GRAVITY_M_S2 = 9.80665
GRAVITY_WORLD_M_S2 = np.array([0.0, 0.0, -STANDARD_GRAVITY_M_S2])
GRAVITY_WORLD_M_S2.flags.writeable = False  # shared by every stage: an in-place change would be everyone's
