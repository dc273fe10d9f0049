"""Physical constants shared by every stage (SI units)."""

# Standard gravity (m/s²). The world frame is z-up (ENU), so gravity is (0, 0, -g) and an IMU at
# rest measures a specific force of (0, 0, +g) rotated into its body frame.
STANDARD_GRAVITY_M_S2 = 9.80665
