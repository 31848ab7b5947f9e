"""Training the three networks from pano's datasets (``pano-policy train``): the datasets as
arrays, the embedding cache, examples and splits, the accelerate loop, presets, and the
reports (metrics, figures, model cards) of a trained model."""
