"""The wire contract shared by every node. Today: the params of each environment as plain data."""

from schemas.params import params_from_dict, params_to_dict

__all__ = ["params_from_dict", "params_to_dict"]
