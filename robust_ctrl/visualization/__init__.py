"""Meshcat 3D playback and the paper's figures.

Import the module you need: :mod:`.plots` (the paper's Figures 3-7 and a
campaign's, with the ``plots`` extra: matplotlib), :mod:`.meshcat` (a run's
playback: it hands on the names of the modules that make a replay, one
concept each) and :mod:`.meshcat_server` (a loopback Meshcat server that
ends with its owner). Nothing is imported here, so that ``import robust_ctrl``
needs neither matplotlib nor a server.
"""
