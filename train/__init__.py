"""Training: preprocessing, networks, the FK layer, losses and the four methods."""
