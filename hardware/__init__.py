"""Device protocols, drivers and the simulated RETINA bench (never imports retina_gui)."""
