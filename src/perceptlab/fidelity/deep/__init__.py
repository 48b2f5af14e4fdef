"""Paper 003, notebook 02: optical flow, the SqueezeNet error classifier and its baselines."""
