"""The HIL campaign panel: run or resume a campaign spec on the bench, frame by frame."""
