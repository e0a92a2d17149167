"""The operator dashboard: a node serving a live page of the graph on this host."""
