"""Models of the carried object and the team: rigid object, grasp matrix and internal wrench,
team, augmented object, the two-arm closed chain, the inertial-parameter regressor and the
desired object motion."""
