"""Change detector: estimates of the new parameters pushed to the agent. Today: the paper's noise model."""

from change_detector.noise import NOISY_KEYS, noisy_estimate

__all__ = ["NOISY_KEYS", "noisy_estimate"]
