"""State estimation: GTSAM smoothing, Kalman and particle filters, sensing."""
