"""The paper's RL comparison methods over ``pano/ImageNav-v0`` with stable-baselines3: the
observation they get (``observation``), their rewards (``rewards``), networks, training methods
(``methods``), training runs (``train``: ``pano-policy baseline train``) and their agents for
``pano-policy eval`` (``agent``: importing this package registers them)."""

from pano_policy.baselines.rl import agent  # noqa: F401  (registers the agents)
