"""Console commands of the experiments package (``dock-plot``, ``dock-campaign``)."""
