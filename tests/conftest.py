"""Shared set-up: messages decoded in tests are checked against the registry, as the nodes check them."""

from agent.envs.registry import RegistryValidator
from schemas.params import install_validator

install_validator(RegistryValidator())
