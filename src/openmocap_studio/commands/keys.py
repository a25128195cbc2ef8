"""``openmocap-studio keys DIR``: CURVE keys for the hub and its camera nodes (docs/nodes.md).

ZeroMQ CURVE (elliptic-curve encryption and authentication) keeps a stranger on
the network from feeding points to the hub or reading the stream. The folder
holds (the names the hub and the nodes both use):

- ``hub.key`` / ``hub.key_secret``: the hub's key pair. The hub loads
  ``hub.key_secret``; every node needs ``hub.key`` (public) to know it talks to
  the real hub;
- ``node.key`` / ``node.key_secret``: the nodes' key pair (``node --keys DIR``
  uses ``node.key_secret`` as its own pair);
- ``authorized/``: the public keys of the clients the hub accepts
  (``node.key`` is copied there; add other nodes' ``.key`` files to admit them).

Light: zmq is imported only when keys are made or read.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from os import PathLike
from pathlib import Path

from openmocap_studio.errors import InputError

HUB_PUBLIC = "hub.key"
HUB_SECRET = "hub.key_secret"
NODE_PUBLIC = "node.key"
NODE_SECRET = "node.key_secret"
AUTHORIZED = "authorized"


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "keys",
        help="make the CURVE keys of the hub and its camera nodes",
        description=f"Write into DIR the hub's key pair ({HUB_PUBLIC}, {HUB_SECRET}), the "
        f"nodes' key pair ({NODE_PUBLIC}, {NODE_SECRET}) and {AUTHORIZED}/ (the public keys "
        "the hub accepts). Give DIR to the hub and to each node as --keys DIR.",
    )
    p.add_argument("dir", metavar="DIR", help="folder for the keys (made if missing)")
    p.add_argument("--force", action="store_true", help="replace keys already in DIR")
    p.set_defaults(func=run)
    return p


def write_keys(directory: str | PathLike[str], *, force: bool = False) -> list[Path]:
    """Make the keys in ``directory`` (see the module docstring); the files written.
    InputError when keys are there already (unless ``force``) or the folder
    cannot be made."""
    import zmq.auth

    folder = Path(directory)
    names = (HUB_PUBLIC, HUB_SECRET, NODE_PUBLIC, NODE_SECRET)
    existing = [folder / n for n in names if (folder / n).exists()]
    if existing and not force:
        raise InputError("keys are already there (--force replaces them)", existing[0])
    authorized = folder / AUTHORIZED
    try:
        authorized.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot make the folder ({exc.strerror})", authorized) from None
    hub_public, hub_secret = zmq.auth.create_certificates(str(folder), "hub")
    node_public, node_secret = zmq.auth.create_certificates(str(folder), "node")
    for secret in (hub_secret, node_secret):
        Path(secret).chmod(0o600)  # a secret key is for its owner's eyes only
    admitted = Path(shutil.copy2(node_public, authorized / NODE_PUBLIC))
    return [Path(hub_public), Path(hub_secret), Path(node_public), Path(node_secret), admitted]


def _load(path: Path, *, secret: bool) -> tuple[bytes, bytes | None]:
    import zmq.auth

    if not path.is_file():
        raise InputError("missing (make the keys with `openmocap-studio keys DIR`)", path)
    try:
        public, secret_key = zmq.auth.load_certificate(str(path))
    except (OSError, ValueError) as exc:
        raise InputError(f"not a key file ({exc})", path) from None
    if secret and not secret_key:
        raise InputError("holds no secret key", path)
    if any(k is not None and len(k) != 40 for k in (public, secret_key)):
        raise InputError("not a CURVE key (40 Z85 characters)", path)
    return public, secret_key


def load_node_keys(directory: str | PathLike[str]):  # -> runtime.node.CurveKeys
    """A node's CURVE keys from ``directory``: its pair from ``node.key_secret``, the
    hub's public key from ``hub.key``. InputError naming a missing or bad file."""
    from openmocap_studio.runtime.node import CurveKeys

    folder = Path(directory)
    if not folder.is_dir():
        raise InputError("not a folder of keys (`openmocap-studio keys DIR` makes one)", folder)
    public, secret = _load(folder / NODE_SECRET, secret=True)
    server, _ = _load(folder / HUB_PUBLIC, secret=False)
    assert secret is not None
    return CurveKeys(public=public, secret=secret, server_public=server)


def run(args: argparse.Namespace) -> int:
    written = write_keys(args.dir, force=args.force)
    for path in written:
        print(path)
    folder = Path(args.dir)
    print(
        f"keys: on the hub machine keep {folder / HUB_SECRET} and {folder / AUTHORIZED}/ "
        f"(openmocap-studio --hub ADDR --keys {folder} ...);\n"
        f"keys: copy to each node machine only {HUB_PUBLIC} and {NODE_SECRET}, e.g.\n"
        f"keys:   ssh pi@NODE mkdir -p keys && scp {folder / HUB_PUBLIC} "
        f"{folder / NODE_SECRET} pi@NODE:keys/\n"
        f"keys:   then on it: openmocap-studio node --hub tcp://HUB:5600 --keys keys ...\n"
        f"keys: never copy {HUB_SECRET} off the hub; secret keys are readable by you only.",
        file=sys.stderr,
    )
    return 0
