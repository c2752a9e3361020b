"""The paper's learned perception (endpoint heatmaps, knot boxes with class, the pull-point cascade) and our
compact CPU networks for the same roles: configs, networks, data, training, model files and inference. Everything
here but ``config`` imports torch (the ``ml`` extra)."""
