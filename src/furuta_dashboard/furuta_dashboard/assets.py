"""The page's third-party browser files: pinned, checked, installed once, served locally.

``web-assets.lock`` names each package by version, download address and the
registry's sha512 integrity. :func:`install` fetches each tarball once,
refuses one whose hash differs, and unpacks the listed files into the
vendor folder (``.venv/share/furuta_dashboard/vendor`` by default); the page
then needs no network. Run by ``scripts/bootstrap.sh``; in a colcon
workspace, ``python3 -m furuta_dashboard.assets install --lock web-assets.lock``.
"""
from __future__ import annotations

import base64
import hashlib
import io
import json
import os
import sys
import tarfile
import urllib.request
from pathlib import Path

ENV_VENDOR = "FURUTA_WEB_VENDOR"


class AssetError(RuntimeError):
    """A browser file is missing, or a download is not what the lock pins."""


def vendor_dir() -> Path:
    """Where the vendored files are: ``$FURUTA_WEB_VENDOR``, else under this Python's prefix."""
    return Path(os.environ.get(ENV_VENDOR) or Path(sys.prefix) / "share" / "furuta_dashboard"
                / "vendor")


def _lock(path: Path) -> list[dict]:
    try:
        return json.loads(Path(path).read_text())["packages"]
    except (OSError, ValueError, KeyError) as exc:
        raise AssetError(f"{path}: not a web-assets lock file ({exc})") from None


def missing(lock: Path, dest: Path | None = None) -> list[str]:
    """The files of ``lock`` not in ``dest`` (default :func:`vendor_dir`)."""
    dest = dest or vendor_dir()
    return [name for pkg in _lock(lock) for name in pkg["files"].values()
            if not (dest / name).is_file()]


def install(lock: Path, dest: Path | None = None, *, timeout_s: float = 60.0) -> list[str]:
    """Fetch, check and unpack every package of ``lock`` not installed yet; files written.

    Raises
    ------
    AssetError
        A download fails, its sha512 is not the lock's, or a listed file is not in it.
    """
    dest = dest or vendor_dir()
    written = []
    for pkg in _lock(lock):
        if all((dest / name).is_file() for name in pkg["files"].values()):
            continue
        try:
            with urllib.request.urlopen(pkg["url"], timeout=timeout_s) as response:
                data = response.read()
        except OSError as exc:
            raise AssetError(f"{pkg['name']} {pkg['version']}: download from {pkg['url']} "
                             f"failed: {exc}") from None
        algo, _, want = pkg["integrity"].partition("-")
        got = base64.b64encode(hashlib.new(algo, data).digest()).decode()
        if got != want:
            raise AssetError(f"{pkg['name']} {pkg['version']}: {algo} of the download is "
                             f"{got}, the lock pins {want}; not installed")
        dest.mkdir(parents=True, exist_ok=True)
        with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
            for member, name in pkg["files"].items():
                try:
                    content = tar.extractfile(member)
                except KeyError:
                    content = None
                if content is None:
                    raise AssetError(f"{pkg['name']} {pkg['version']}: no {member} in it")
                (dest / name).write_bytes(content.read())
                written.append(name)
    return written


def main(argv: list[str] | None = None) -> int:
    import argparse
    parser = argparse.ArgumentParser(prog="python -m furuta_dashboard.assets",
                                     description="install the dashboard's browser files")
    parser.add_argument("action", choices=("install", "check"))
    parser.add_argument("--lock", default="web-assets.lock", type=Path)
    parser.add_argument("--dest", type=Path, help=f"default: {vendor_dir()}")
    args = parser.parse_args(argv)
    try:
        if args.action == "install":
            for name in install(args.lock, args.dest):
                print(f"installed {name}", file=sys.stderr)
            return 0
        gone = missing(args.lock, args.dest)
        if gone:
            print(f"missing: {', '.join(gone)}", file=sys.stderr)
        return 1 if gone else 0
    except AssetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
