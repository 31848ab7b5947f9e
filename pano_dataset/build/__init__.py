"""``pano-dataset build``: the config, the dataset kinds, shards and their jobs, the staging
folder, the executor, the estimate, and the run that ties them together."""
