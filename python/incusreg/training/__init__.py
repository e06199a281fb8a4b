"""Training: the networks, their losses, the training loop, the shipped recipes, and the jobs that
train, export and join the coordinate-map networks and the locator."""
