"""The robot in its world: poses, the robot's configuration, collision checks, the pybullet
simulator and the 2D navigation map. Used by the dataset builders and by pano_policy alike."""
