"""Arms: robot data and catalogue, the Pinocchio arm at a base pose, its operational-space
terms and the compensation of its passive joint torques."""
