"""The feasibility panel: the class map of (f_r, f_c) over a FoV range (paper section 4.2)."""
