"""pano_dataset: scenes, simulator, navigation maps and dataset builders for pano."""

__version__ = "0.1.0"
