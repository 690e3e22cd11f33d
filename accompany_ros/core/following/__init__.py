"""Following baselines the paper compares the admittance method against."""
