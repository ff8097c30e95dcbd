"""NSGA-II mission segregation (pymoo): the paper's outer loop."""
