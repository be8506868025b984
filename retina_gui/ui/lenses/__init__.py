"""The lens configuration panel (paper sections 4.1-4.3): lens lists, schematic, spot diagrams,
camera envelope, and the design search dialog."""
