"""Compensation of the facility errors (paper sections 5.1 and 5.3): upstream and downstream."""
