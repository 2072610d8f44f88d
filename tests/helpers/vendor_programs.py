"""The vendors' own example programs, obtained at test time from their published release.

ur_rtde publishes its ``examples/py`` inside its source distribution on PyPI. The contract
tests run those programs *unchanged* (only the robot's address is substituted, as the
examples' own comments ask) against the simulated controller. Nothing of the vendor's code is
committed here: the archive is downloaded from PyPI, checked against the SHA-256 pinned below,
and unpacked into a cache directory (``TRAJGEN_VENDOR_CACHE``, default
``~/.cache/trajgen-tests``).

DynamixelSDK publishes no example programs on PyPI (its source distribution holds the package
only), so the Dynamixel contract tests stay replays of those programs' call sequences.
"""

from __future__ import annotations

import hashlib
import io
import os
import subprocess
import sys
import tarfile
import urllib.request
from pathlib import Path, PurePosixPath

#: The ur_rtde release the examples come from: the version the tests' client is.
UR_RTDE_VERSION = "1.6.5"
UR_RTDE_SDIST = (
    "https://files.pythonhosted.org/packages/79/11/"
    "5f3dc66a5ba608830ffa83bdaa8808562172b6332f8aaf9bdafeb22e2df2/ur_rtde-1.6.5.tar.gz"
)
UR_RTDE_SHA256 = "3d5b6c6bf73346b806d146f128537abd2afb1d769f4a9c8b3ef5a884fab0bcfa"

#: How the examples name the robot: the literals substituted by :func:`adapt`.
ADDRESS_LITERALS = ('"127.0.0.1"', '"localhost"', "'localhost'", '"192.168.56.101"')


def cache_dir() -> Path:
    """Where downloaded vendor releases are kept."""
    root = os.environ.get("TRAJGEN_VENDOR_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "trajgen-tests"


def _download(target: Path) -> bytes:
    """The sdist's bytes: from PyPI's file host, else through pip (its index settings)."""
    try:
        with urllib.request.urlopen(UR_RTDE_SDIST, timeout=60) as response:
            return bytes(response.read())
    except OSError as direct:
        target.mkdir(parents=True, exist_ok=True)
        done = subprocess.run(
            [
                sys.executable, "-m", "pip", "download", "--no-deps", "--no-binary", ":all:",
                f"ur_rtde=={UR_RTDE_VERSION}", "-d", str(target), "-q",
            ],
            capture_output=True, text=True, timeout=300, check=False,
        )  # fmt: skip
        archive = target / f"ur_rtde-{UR_RTDE_VERSION}.tar.gz"
        if done.returncode != 0 or not archive.exists():
            raise RuntimeError(
                f"cannot download ur_rtde {UR_RTDE_VERSION}'s source distribution from PyPI "
                f"(the contract tests run its examples/py): {direct}; pip: {done.stderr[-500:]}"
            ) from direct
        return archive.read_bytes()


def ur_rtde_examples() -> Path:
    """The directory of ur_rtde's ``examples/py`` programs (and its LICENSE), unpacked.

    Raises
    ------
    RuntimeError
        The archive cannot be downloaded, or its SHA-256 is not the pinned one.
    """
    home = cache_dir() / f"ur_rtde-{UR_RTDE_VERSION}"
    examples = home / "examples" / "py"
    if (home / ".complete").exists():
        return examples
    data = _download(home)
    digest = hashlib.sha256(data).hexdigest()
    if digest != UR_RTDE_SHA256:
        raise RuntimeError(
            f"ur_rtde-{UR_RTDE_VERSION}.tar.gz has SHA-256 {digest}, not the pinned "
            f"{UR_RTDE_SHA256}: refusing to run it"
        )
    prefix = PurePosixPath(f"ur_rtde-{UR_RTDE_VERSION}")
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as archive:
        for member in archive.getmembers():
            path = PurePosixPath(member.name)
            if not member.isfile() or ".." in path.parts or path.parts[:1] != prefix.parts:
                continue
            inner = path.relative_to(prefix)
            if inner.parts[:2] == ("examples", "py") or str(inner) == "LICENSE":
                out = home.joinpath(*inner.parts)
                out.parent.mkdir(parents=True, exist_ok=True)
                source = archive.extractfile(member)
                assert source is not None
                out.write_bytes(source.read())
    (home / ".complete").write_text(UR_RTDE_SHA256)
    return examples


def adapt(source: str, host: str) -> str:
    """The program with every robot address literal replaced by ``host``.

    Raises
    ------
    ValueError
        The program names no robot address this function knows (it would talk to a real
        robot, or to nothing).
    """
    count = sum(source.count(literal) for literal in ADDRESS_LITERALS)
    if count == 0:
        raise ValueError("the example names no robot address that can be adapted")
    for literal in ADDRESS_LITERALS:
        source = source.replace(literal, repr(host))
    return source
