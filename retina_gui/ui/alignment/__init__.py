"""The bench alignment panel: stage targets, moves or operator prompts, and alignment measured
from a dot grid on the camera."""
