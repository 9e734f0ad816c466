"""The judge app: real people score trajectories in a browser (issue 11)."""
