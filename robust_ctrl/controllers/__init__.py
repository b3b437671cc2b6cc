"""Controllers behind one interface: :class:`Controller`."""
