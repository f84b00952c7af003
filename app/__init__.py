"""beamavc browser laboratory (viser front end of :mod:`beamavc_core`)."""
