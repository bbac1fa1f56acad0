"""Files: scenario loading and run folders. This is an edge: the core never imports it."""
