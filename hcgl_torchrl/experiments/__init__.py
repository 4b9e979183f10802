"""Control graphs of the thesis experiments (Chapter 4), each written to read like its figure."""
from .ship_steering import ship_errors, ship_steering_graph

__all__ = ["ship_steering_graph", "ship_errors"]
