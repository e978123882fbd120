"""Parameter estimation: the paper noise model and estimates fitted from observed transitions."""
