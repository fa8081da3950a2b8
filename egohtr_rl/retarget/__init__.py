"""Human motion -> G1 reference motion with mink IK."""
