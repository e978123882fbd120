"""docker-compose.yml cannot run here (no Docker engine); check that it is coherent."""

from __future__ import annotations

from pathlib import Path

import yaml

from agent.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent


def test_compose_services_run_valid_commands() -> None:
    spec = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    services = spec["services"]
    assert set(services) == {"router", "simulator", "detector", "agent"}
    assert services["router"]["image"].startswith("eclipse/zenoh")
    runs = set()
    for name in ("simulator", "detector", "agent"):
        svc = services[name]
        assert svc["environment"]["ZENOH_MODE"] == "client"
        assert svc["environment"]["ZENOH_CONNECT"] == "tcp/router:7447"
        args = build_parser().parse_args(svc["command"])  # the same CLI the image's entrypoint runs
        assert args.cmd == name
        runs.add((args.run, args.env))
    assert len(runs) == 1  # all three nodes on one run and one environment
    assert (ROOT / "Dockerfile").exists()
