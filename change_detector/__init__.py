"""The change-detector node: estimates of the world's parameters, pushed to the agent."""
