"""Meshcat 3D playback and the paper's figures."""
