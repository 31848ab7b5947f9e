"""pano_policy: the paper's three networks (autoencoder, navigation policy, goal checker) as
LeRobot policies, the navigator and its evaluation. It builds on pano_dataset's simulator,
scenes and planner; pano_dataset never imports it."""
