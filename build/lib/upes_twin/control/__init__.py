"""What decides the assist: the controller interface and registry, intent sources, assist modes."""
