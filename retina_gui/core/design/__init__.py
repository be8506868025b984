"""Real-ray optical design of the facility (paper section 4.3): glasses, commercial lenses, a
vectorised sequential tracer, spot analyses, the facility model and the low-aberration search."""
