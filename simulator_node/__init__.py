"""The world: gymnasium environments whose physics change between steps, and the simulator node."""
