"""The filter: the seed EKF model (pure), timing policies, dead reckoning."""
