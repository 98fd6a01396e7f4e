"""Finding Debian's TORCS and building the bridge robot against its headers.

``mixgail torcs doctor``, which reports on both, is :mod:`mixgail.envs.torcs.doctor`.

Nothing is written into the system's folders: the robot is compiled into a user cache
(``$MIXGAIL_TORCS_CACHE``, else ``$XDG_CACHE_HOME/mixgail/torcs``, else
``~/.cache/mixgail/torcs``), and every run gets its own library and local folders
(:mod:`mixgail.envs.torcs.launch`).

The headers come from Debian's source package (``apt-get source --download-only torcs``, which
needs a ``deb-src`` entry for the installed suite); only ``src/interfaces``,
``src/libs/{tgf,robottools,math}`` and ``src/linux`` are kept, with ``src/libs/math`` as
``tmath/`` (``track.h`` includes ``<tmath/linalg_t.h>``). ``libplib-dev`` provides ``plib/sg.h``.
"""

from __future__ import annotations

import glob
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from mixgail.errors import MixgailError

__all__ = [
    "TorcsPaths", "APT_RUNTIME", "APT_BUILD", "cache_dir", "find_torcs", "find_system_torcs",
    "install", "doctor", "installed_tracks", "installed_cars", "missing_runtime_message",
]

APT_RUNTIME = ("torcs", "torcs-data")
"""Debian packages needed to run TORCS."""
APT_BUILD = ("g++", "libplib-dev")
"""Debian packages needed to build the bridge robot."""
ROBOT_NAME = "mixgail"
"""The robot module's name: <libdir>/drivers/mixgail/mixgail.so, entry ``mixgail()``."""
_SOURCE = Path(__file__).with_name("bridge.cpp")
_HEADER_GLOBS = ("src/interfaces/*.h", "src/libs/tgf/*.h", "src/libs/robottools/*.h",
                 "src/linux/*.h")
_MATH_GLOB = "src/libs/math/*.h"


def cache_dir() -> Path:
    """The user cache that holds the headers and the built robot."""
    if os.environ.get("MIXGAIL_TORCS_CACHE"):
        return Path(os.environ["MIXGAIL_TORCS_CACHE"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mixgail" / "torcs"


def _source_tag() -> str:
    """A short hash of bridge.cpp: a changed source needs a new build."""
    return hashlib.sha256(_SOURCE.read_bytes()).hexdigest()[:12]


def robot_path() -> Path:
    """Where the robot built from the current bridge.cpp lives (it may not exist yet)."""
    return cache_dir() / f"bridge-{_source_tag()}" / ROBOT_NAME / f"{ROBOT_NAME}.so"


def include_dir() -> Path:
    """The cached TORCS headers."""
    return cache_dir() / "include"


@dataclass(frozen=True)
class TorcsPaths:
    """Where the pieces of an installed TORCS are."""

    bin: Path
    """``torcs-bin`` itself (not the ``torcs`` wrapper, which rewrites ``~/.torcs``)."""
    lib: Path
    """Its folder: ``lib/`` (LD_LIBRARY_PATH) and ``modules/`` are inside."""
    data: Path
    """The torcs-data folder (``tracks/``, ``cars/``, ``categories/``): the working directory."""
    robot: Path
    """The built bridge robot (``mixgail.so``)."""


def find_system_torcs() -> tuple[Path | None, Path | None]:
    """``(torcs-bin, data folder)`` of an installed TORCS; None for what is missing.

    ``$MIXGAIL_TORCS_BIN`` and ``$MIXGAIL_TORCS_DATA`` override the search of Debian's paths.
    """
    env_bin = os.environ.get("MIXGAIL_TORCS_BIN")
    bins = [env_bin] if env_bin else sorted(glob.glob("/usr/lib/*/torcs/torcs-bin")) + [
        "/usr/lib/torcs/torcs-bin", "/usr/local/lib/torcs/torcs-bin"]
    binary = next((Path(b) for b in bins if b and os.access(b, os.X_OK)), None)
    env_data = os.environ.get("MIXGAIL_TORCS_DATA")
    datas = [env_data] if env_data else ["/usr/share/games/torcs", "/usr/local/share/games/torcs",
                                         "/usr/share/torcs"]
    data = next((Path(d) for d in datas if d and (Path(d) / "tracks").is_dir()), None)
    return binary, data


def missing_runtime_message() -> str:
    """The one line shown when TORCS is not installed."""
    return ("TORCS is not installed: apt-get install -y " + " ".join(APT_RUNTIME)
            + " (then: mixgail torcs install)")


def unavailable_reason() -> str | None:
    """Why TORCS cannot run here (the one-line message of :func:`find_torcs`), or None."""
    try:
        find_torcs()
    except MixgailError as exc:
        return str(exc)
    return None


def find_torcs() -> TorcsPaths:
    """The installed TORCS and the built robot.

    Raises:
        MixgailError: TORCS is not installed (the message names the apt packages), or the
            robot is not built for the current bridge source (run ``mixgail torcs install``).
    """
    binary, data = find_system_torcs()
    if binary is None or data is None:
        raise MixgailError(missing_runtime_message())
    robot = robot_path()
    if not robot.is_file():
        raise MixgailError("the TORCS bridge robot is not built (or bridge.cpp changed): run "
                           "`mixgail torcs install` (`mixgail torcs doctor` says what is missing)")
    return TorcsPaths(bin=binary, lib=binary.parent, data=data, robot=robot)


def _list_tree(data: Path, kind: str) -> dict[str, str]:
    out: dict[str, str] = {}
    if kind == "tracks":
        for cat in sorted((data / "tracks").iterdir()):
            if not cat.is_dir():
                continue
            for tr in sorted(cat.iterdir()):
                if (tr / f"{tr.name}.xml").is_file():
                    out.setdefault(tr.name, cat.name)
    else:
        for car in sorted((data / "cars").iterdir()):
            if (car / f"{car.name}.xml").is_file():
                out[car.name] = car.name
    return out


def installed_tracks(data: Path | None = None) -> dict[str, str]:
    """Installed tracks: ``{name: category}`` (``road``, ``oval``, ``dirt``)."""
    data = data or find_system_torcs()[1]
    if data is None:
        raise MixgailError(missing_runtime_message())
    return _list_tree(data, "tracks")


def installed_cars(data: Path | None = None) -> list[str]:
    """Installed car models (``car1-trb1``, ...)."""
    data = data or find_system_torcs()[1]
    if data is None:
        raise MixgailError(missing_runtime_message())
    return list(_list_tree(data, "cars"))


# ------------------------------------------------------------------------- install
def _run(cmd: list[str], cwd: Path | None = None, timeout: float = 600.0) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)


def _deb_source_hint() -> str:
    """The commands that add a deb-src entry mirroring this machine's first deb entry."""
    uri, suite = None, None
    for path in sorted(glob.glob("/etc/apt/sources.list.d/*.sources")):
        text = Path(path).read_text(errors="replace")
        for stanza in text.split("\n\n"):
            kv = dict(re.findall(r"^(\w[\w-]*):\s*(.+)$", stanza, flags=re.M))
            if "deb" in kv.get("Types", "").split() and kv.get("URIs") and kv.get("Suites"):
                uri, suite = kv["URIs"].split()[0], kv["Suites"].split()[0]
                break
        if uri:
            break
    if uri is None and os.path.exists("/etc/apt/sources.list"):
        for line in Path("/etc/apt/sources.list").read_text(errors="replace").splitlines():
            m = re.match(r"^deb\s+(?:\[[^\]]*\]\s+)?(\S+)\s+(\S+)", line)
            if m:
                uri, suite = m.group(1), m.group(2)
                break
    if uri is None:
        return ("add a deb-src entry for your Debian suite to /etc/apt/sources.list.d/, then "
                "apt-get update")
    return (f"printf 'Types: deb-src\\nURIs: {uri}\\nSuites: {suite}\\nComponents: main\\n"
            "Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg\\n' > "
            "/etc/apt/sources.list.d/mixgail-deb-src.sources && apt-get update")


def _extract_headers(tarball: Path, dest: Path) -> None:
    """Unpack the needed headers of a torcs source tarball into ``dest`` (flat + tmath/)."""
    with tempfile.TemporaryDirectory(prefix="mixgail-torcs-src-") as tmp:
        if shutil.which("tar"):
            pats = [f"*/{g}" for g in _HEADER_GLOBS + (_MATH_GLOB,)]
            r = _run(["tar", "-xf", str(tarball), "-C", tmp, "--wildcards", *pats])
            if r.returncode != 0:
                raise MixgailError(f"could not unpack {tarball.name}: "
                                  + "; ".join(line for line in r.stderr.strip().splitlines() if line)[:300])
        else:  # pragma: no cover - Debian always has tar
            import tarfile

            with tarfile.open(tarball) as tf:
                members = [m for m in tf.getmembers() if m.name.endswith(".h") and any(
                    re.search(g.replace("*", "[^/]*") + "$", m.name)
                    for g in _HEADER_GLOBS + (_MATH_GLOB,))]
                tf.extractall(tmp, members=members, filter="data")
        roots = [p for p in Path(tmp).iterdir() if p.is_dir()]
        if not roots:
            raise MixgailError(f"{tarball.name} holds no torcs source tree")
        _copy_headers(roots[0], dest)


def _copy_headers(tree: Path, dest: Path) -> None:
    """Copy the needed headers from an unpacked torcs source tree into ``dest``."""
    (dest / "tmath").mkdir(parents=True, exist_ok=True)
    n = 0
    for pattern in _HEADER_GLOBS:
        for h in tree.glob(pattern):
            shutil.copy2(h, dest / h.name)
            n += 1
    for h in tree.glob(_MATH_GLOB):
        shutil.copy2(h, dest / "tmath" / h.name)
        n += 1
    for required in ("robot.h", "car.h", "track.h", "raceman.h", "tgf.h", "robottools.h",
                     "osspec.h", "tmath/linalg_t.h"):
        if not (dest / required).is_file():
            raise MixgailError(f"the torcs source at {tree} lacks {required}")


def fetch_headers(source: Path | None = None, log=print, refresh: bool = False) -> Path:
    """Cache the TORCS headers (from ``source``: an unpacked tree or an orig tarball; else
    ``apt-get source --download-only torcs``). Returns the include folder.

    Cached headers are kept unless ``source`` is given or ``refresh``; either way they are
    replaced only once the new ones are complete (a bad ``source`` leaves them as they were).
    """
    inc = include_dir()
    if (inc / "robot.h").is_file() and source is None and not refresh:
        return inc
    tmp_inc = inc.with_name("include.tmp")
    shutil.rmtree(tmp_inc, ignore_errors=True)
    if source is not None:
        source = Path(source).expanduser()
        if source.is_dir():
            _copy_headers(source, tmp_inc)
        elif source.is_file():
            _extract_headers(source, tmp_inc)
        else:
            raise MixgailError(f"--source {source}: no such file or folder")
    else:
        if shutil.which("apt-get") is None:
            raise MixgailError("apt-get not found: pass --source with a torcs 1.3.7 source tree")
        with tempfile.TemporaryDirectory(prefix="mixgail-torcs-dl-") as dl:
            log("downloading Debian's torcs source package (about 400 MB) ...")
            r = _run(["apt-get", "source", "--download-only", "torcs"], cwd=Path(dl), timeout=900)
            tarballs = sorted(Path(dl).glob("torcs_*.orig.tar.*"))
            if r.returncode != 0 or not tarballs:
                raise MixgailError("apt-get source torcs failed (no deb-src entry?): "
                                   + _deb_source_hint())
            log(f"unpacking the headers from {tarballs[0].name} ...")
            _extract_headers(tarballs[0], tmp_inc)
    shutil.rmtree(inc, ignore_errors=True)
    tmp_inc.rename(inc)
    return inc


def build_robot(lib: Path, log=print) -> Path:
    """Compile bridge.cpp into the cache; returns the module path."""
    cxx = os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++")
    if cxx is None:
        raise MixgailError("no C++ compiler: apt-get install -y " + " ".join(APT_BUILD))
    if not Path("/usr/include/plib/sg.h").is_file():
        raise MixgailError("plib headers missing: apt-get install -y libplib-dev")
    out = robot_path()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".so.tmp")
    cmd = [cxx, "-O2", "-std=c++17", "-fPIC", "-shared", "-Wall", "-Wno-unused-parameter",
           f"-I{include_dir()}", "-o", str(tmp), str(_SOURCE), f"-L{lib / 'lib'}",
           "-lrobottools", "-ltgf", "-ldl",
           # Without nodelete the engine unloads and reloads the module every race (and its
           # socket and state with it).
           "-Wl,-z,nodelete", "-Wl,--no-undefined"]
    log("building the bridge robot ...")
    r = _run(cmd, timeout=300)
    if r.returncode != 0:
        raise MixgailError(f"building the bridge robot failed: {r.stderr.strip()[-800:]}")
    tmp.rename(out)
    return out


def install(source: Path | None = None, force: bool = False, log=print) -> TorcsPaths:
    """``mixgail torcs install``: cache the headers and build the robot (idempotent)."""
    binary, data = find_system_torcs()
    if binary is None or data is None:
        raise MixgailError(missing_runtime_message())
    # --force fetches again, but never deletes the cache before the new headers are in hand.
    fetch_headers(source, log=log, refresh=force)
    robot = robot_path()
    if force or not robot.is_file():
        build_robot(binary.parent, log=log)
    else:
        log(f"bridge robot up to date: {robot}")
    return find_torcs()
