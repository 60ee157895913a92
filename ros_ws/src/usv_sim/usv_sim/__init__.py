"""Simulator and formation manager nodes of the USV formation graph."""
