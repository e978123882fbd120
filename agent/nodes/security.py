"""A wire that lets in only who belongs: a CA, one certificate per role and one Zenoh config per role.

Every node and command is a client of one router, over mutual TLS only. The router knows each client by its
certificate's common name (the role) and applies Zenoh's access control, which denies by default:

* every role may subscribe and query under ``pamcts/**``, and the router delivers anything under it;
* only the operator may put ``control/change``; only the simulator may put ``sim/*``, the detector
  ``detector/*`` and the agent ``agent/*``; each answers queries and holds a liveliness token only on its own
  keys (:data:`WRITES`);
* the viewer writes nothing.

:func:`write_certs` is ``pamcts certs --out DIR``: ``DIR/ca.pem`` (and its key, to sign more later),
``DIR/<role>.pem`` and ``DIR/<role>-key.pem``, and ``DIR/<role>.json5``, whose file paths are relative to
``DIR`` (:func:`agent.nodes.runtime.zenoh_config` takes them so), so the directory can be moved or mounted.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from schemas import keys

ROLES = ("router", "simulator", "detector", "agent", "operator", "viewer")
ANY_RUN = "*"


@dataclass(frozen=True)
class Writes:
    """What one role may send into the network: puts, query answers and liveliness tokens, by key expression."""

    put: tuple[str, ...] = ()
    answer: tuple[str, ...] = ()
    token: tuple[str, ...] = ()


def _node(node: str, put: tuple[str, ...], answer: tuple[str, ...] = ()) -> Writes:
    return Writes(put=put, answer=(*answer, keys.status(ANY_RUN, node)), token=(keys.alive(ANY_RUN, node),))


#: The keys each role may write (of every run); the router's own session is not filtered by its ACL.
WRITES: dict[str, Writes] = {
    "simulator": _node("simulator", (keys.state(ANY_RUN), keys.true_params(ANY_RUN)), (keys.true_params(ANY_RUN),)),
    "detector": _node("detector", (keys.estimate(ANY_RUN),), (keys.estimate(ANY_RUN),)),
    "agent": _node("agent", (keys.decision(ANY_RUN), keys.alpha(ANY_RUN))),
    "operator": Writes(put=(keys.change(ANY_RUN),)),
    "viewer": Writes(),
}
READ = ("declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query")
DELIVER = ("put", "delete", "reply", "query", "declare_subscriber", "declare_queryable", "liveliness_token",
           "declare_liveliness_subscriber", "liveliness_query")
SCOPE = "pamcts/**"


def access_control() -> dict[str, Any]:
    """The router's ``access_control`` section: deny by default, the reads of every role, the writes of
    :data:`WRITES` for the role a client's certificate names."""
    clients = [r for r in ROLES if r != "router"]
    rules: list[dict[str, Any]] = [
        {"id": "read", "permission": "allow", "flows": ["ingress"], "messages": list(READ), "key_exprs": [SCOPE]},
        {"id": "deliver", "permission": "allow", "flows": ["egress"], "messages": list(DELIVER),
         "key_exprs": [SCOPE]},
    ]
    policies: list[dict[str, Any]] = [{"rules": ["read", "deliver"], "subjects": list(clients)}]
    for role in clients:
        w, ids = WRITES[role], []
        for what, messages, exprs in (("put", ["put"], w.put), ("answer", ["declare_queryable", "reply"], w.answer),
                                      ("token", ["liveliness_token"], w.token)):
            if exprs:
                ids.append(f"{role}-{what}")
                rules.append({"id": ids[-1], "permission": "allow", "flows": ["ingress"], "messages": messages,
                              "key_exprs": list(exprs)})
        if ids:
            policies.append({"rules": ids, "subjects": [role]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": [{"id": r, "cert_common_names": [r]} for r in clients], "policies": policies}


def role_config(role: str, router: str, listen: str) -> dict[str, Any]:
    """The Zenoh config of ``role``: the router listens on ``listen`` with the ACL, every other role is a client
    of ``router``; TLS only, with mutual authentication; certificate paths relative to the config's folder."""
    tls: dict[str, Any] = {"root_ca_certificate": "ca.pem", "enable_mtls": True}
    side = "listen" if role == "router" else "connect"
    tls.update({f"{side}_private_key": f"{role}-key.pem", f"{side}_certificate": f"{role}.pem"})
    cfg: dict[str, Any] = {"scouting": {"multicast": {"enabled": False}},
                           "transport": {"link": {"protocols": ["tls"], "tls": tls}}}
    if role == "router":
        cfg.update(mode="router", listen={"endpoints": [listen]}, access_control=access_control())
    else:
        cfg.update(mode="client", connect={"endpoints": [router]})
    return cfg


def _check(hosts: list[str], days: int, router: str, listen: str) -> None:
    from agent.errors import StartupError
    from agent.nodes.runtime import check_endpoints

    if not hosts or any(not h or "/" in h for h in hosts):
        raise StartupError(f"host: {hosts!r}; give one or more names or addresses the router is reached at")
    if not 1 <= days <= 36500:
        raise StartupError(f"days: {days!r} is outside the accepted range [1, 36500]")
    for field, ep in (("router", router), ("listen", listen)):
        check_endpoints([ep], f"--{field}")
        if not ep.startswith("tls/"):
            raise StartupError(f"--{field}: {ep!r} is not a tls/ endpoint (the configs allow TLS only)")


def write_certs(out: Path, hosts: list[str], router: str = "tls/localhost:7447", listen: str = "tls/0.0.0.0:7447",
                days: int = 825, keep: bool = False) -> dict[str, Any]:
    """Write the CA, the roles' certificates and keys (keys readable by their owner only) and their Zenoh
    configs into ``out``. ``hosts``: the router certificate's DNS names and IP addresses (what clients connect
    to). ``keep``: a folder that already holds a CA is left as it is. Returns what was written."""
    from agent.errors import StartupError

    _check(hosts, days, router, listen)
    out = Path(out)
    if (out / "ca.pem").exists():
        if keep:
            return {"out": str(out), "kept": True, "roles": list(ROLES)}
        raise StartupError(f"out: {out} already holds a CA (ca.pem); give --keep to leave it, or another folder")
    out.mkdir(parents=True, exist_ok=True)
    ca_key, ca = _ca(days)
    _write(out / "ca-key.pem", _key_pem(ca_key), private=True)
    _write(out / "ca.pem", _cert_pem(ca))
    for role in ROLES:
        key, cert = _issue(role, ca_key, ca, hosts if role == "router" else [], days)
        _write(out / f"{role}-key.pem", _key_pem(key), private=True)
        _write(out / f"{role}.pem", _cert_pem(cert))
        _write(out / f"{role}.json5", json.dumps(role_config(role, router, listen), indent=2).encode())
    return {"out": str(out), "kept": False, "roles": list(ROLES), "router": router, "listen": listen,
            "hosts": hosts, "days": days}


def _write(path: Path, data: bytes, private: bool = False) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def _validity(days: int) -> tuple[datetime.datetime, datetime.datetime]:
    now = datetime.datetime.now(datetime.UTC)
    return now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=days)


def _ca(days: int) -> tuple[Any, Any]:
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "pamcts CA")])
    start, end = _validity(days)
    usage = x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True, content_commitment=False,
                          key_encipherment=False, data_encipherment=False, key_agreement=False, encipher_only=False,
                          decipher_only=False)
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(key.public_key())
            .serial_number(x509.random_serial_number()).not_valid_before(start).not_valid_after(end)
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(usage, critical=True)
            .sign(key, hashes.SHA256()))
    return key, cert


def _issue(role: str, ca_key: Any, ca: Any, hosts: list[str], days: int) -> tuple[Any, Any]:
    """A key and a certificate for ``role`` (its common name), signed by the CA; the router's names ``hosts``."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    start, end = _validity(days)
    usages = [ExtendedKeyUsageOID.SERVER_AUTH] if role == "router" else [ExtendedKeyUsageOID.CLIENT_AUTH]
    builder = (x509.CertificateBuilder().subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, role)]))
               .issuer_name(ca.subject).public_key(key.public_key()).serial_number(x509.random_serial_number())
               .not_valid_before(start).not_valid_after(end)
               .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
               .add_extension(x509.ExtendedKeyUsage(usages), critical=False))
    if hosts:
        builder = builder.add_extension(x509.SubjectAlternativeName([_san(h) for h in hosts]), critical=False)
    return key, builder.sign(ca_key, hashes.SHA256())


def _san(host: str) -> Any:
    from cryptography import x509

    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)


def _key_pem(key: Any) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _cert_pem(cert: Any) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return cert.public_bytes(serialization.Encoding.PEM)
