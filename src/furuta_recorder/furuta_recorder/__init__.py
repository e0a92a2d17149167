"""The recorder node (the graph's topics into a bag) and the player of recorded messages."""
