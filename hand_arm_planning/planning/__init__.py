"""Planning pieces that know nothing about hands: roadmap, graph search, smoothing."""
