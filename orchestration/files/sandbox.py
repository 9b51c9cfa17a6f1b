"""What an SSP file may make this process read, extract and run.

A system file is data: its paths and its archive's sizes are not trusted. The FMUs it names
are native code, so a component ``source`` (like a ParameterBinding's ``.ssv`` source) must
stay inside the ``.ssp`` / below the ``.ssd``'s folder (:func:`contained_member`,
:func:`contained_path`), unless the user passes ``--allow-external-fmus``
(``allow_external_fmus=True``) for FMUs. From an ``.ssp`` only the referenced entries are
extracted (:func:`extract_members`), at most :data:`DEFAULT_SIZE_LIMIT` bytes by default,
checked against the sizes the archive declares and against the bytes actually written; into a
folder of the reading process (:func:`extraction_folder`) that its reader removes, and that the
next reader removes if that process died first.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import zipfile
from pathlib import Path, PurePosixPath
from urllib.parse import unquote, urlsplit

#: default limit [bytes] of what one .ssp may extract (its SSD, referenced FMUs and .ssv files)
DEFAULT_SIZE_LIMIT = 300 * 10**6
ALLOW_EXTERNAL_FLAG = "--allow-external-fmus"
SIZE_LIMIT_FLAG = "--ssp-size-limit"
#: + "<pid>-": a name no other temporary folder of the project has (mkdtemp suffixes have no "-")
_PREFIX = "timoshenko-ssp-"


class SourceRefused(ValueError):
    """A source that leaves the archive / the .ssd's folder (the reason is the message)."""


def contained_member(source: str) -> PurePosixPath:
    """The relative path ``source`` names (URL-decoded), or SourceRefused when it is a URL, an
    absolute path or climbs with '..'."""
    parts = urlsplit(source)
    relative = PurePosixPath(unquote(parts.path))
    if parts.scheme or parts.netloc or parts.query or parts.fragment:
        raise SourceRefused("only a relative path inside the SSP / below the .ssd's folder")
    if relative.is_absolute() or ".." in relative.parts or not relative.parts:
        raise SourceRefused("absolute paths and '..' may not leave the SSP / the .ssd's folder")
    return relative


def contained_path(source: str, base_dir: Path) -> Path:
    """The resolved file ``source`` names below ``base_dir`` (symbolic links followed: one
    pointing out is refused too), or SourceRefused."""
    root = Path(base_dir).resolve()
    path = (root / contained_member(source)).resolve()
    if not path.is_relative_to(root):
        raise SourceRefused(f"it resolves to {path}, outside {root}")
    return path


class ArchiveTooLarge(ValueError):
    """What an .ssp would extract exceeds the limit (the message says how much)."""


def _too_large(origin: str, amount: str, limit: int) -> ArchiveTooLarge:
    return ArchiveTooLarge(
        f"{origin}: the entries it references {amount}, more than the limit of {limit} bytes "
        f"({SIZE_LIMIT_FLAG} MB, API: ssp_size_limit=bytes)")


def check_declared(origin: str, infos: list[zipfile.ZipInfo], limit: int) -> None:
    declared = sum(info.file_size for info in infos)
    if declared > limit:
        raise _too_large(origin, f"declare {declared} bytes uncompressed", limit)


class Budget:
    """The bytes an archive may still give (shared by its entries)."""

    def __init__(self, origin: str, limit: int):
        self.origin, self.limit, self.used = origin, limit, 0

    def take(self, count: int) -> None:
        self.used += count
        if self.used > self.limit:  # the directory lied about the sizes
            raise _too_large(self.origin, "hold more than their declared sizes and exceed "
                                          "the limit while extracting", self.limit)


def _copy(archive: zipfile.ZipFile, info: zipfile.ZipInfo, sink, budget: Budget) -> None:
    with archive.open(info) as source:
        while chunk := source.read(1 << 20):
            budget.take(len(chunk))
            sink.write(chunk)


def read_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, budget: Budget) -> bytes:
    import io

    buffer = io.BytesIO()
    _copy(archive, info, buffer, budget)
    return buffer.getvalue()


def extract_members(archive: zipfile.ZipFile, members: dict[PurePosixPath, zipfile.ZipInfo],
                    folder: Path, budget: Budget) -> None:
    """Write each member (a contained relative path) below ``folder``, counting the bytes
    (:func:`check_declared` first: nothing is written when the directory declares too much)."""
    for member, info in members.items():
        target = folder / member
        target.parent.mkdir(parents=True, exist_ok=True)
        with open(target, "wb") as sink:
            _copy(archive, info, sink, budget)


def archive_members(archive: zipfile.ZipFile) -> dict[PurePosixPath, zipfile.ZipInfo]:
    """The archive's file entries by normalized path (entries that are not contained paths
    can never be referenced, so they are left out)."""
    members = {}
    for info in archive.infolist():
        if info.is_dir():
            continue
        try:
            members[contained_member(info.filename.replace("\\", "/"))] = info
        except SourceRefused:
            continue
    return members


def extraction_folder() -> Path:
    """A new private folder for one .ssp's extraction; folders left by processes that died
    (killed, crashed) are removed first."""
    remove_orphans(Path(tempfile.gettempdir()), _PREFIX)
    return Path(tempfile.mkdtemp(prefix=f"{_PREFIX}{os.getpid()}-"))


def remove_orphans(root: Path, prefix: str) -> None:
    """Remove the folders ``<prefix><pid>-*`` in ``root`` of this user's processes that no
    longer exist (killed or crashed before they could remove their own)."""
    for folder in root.glob(prefix + "*"):
        try:
            pid = int(folder.name[len(prefix):].split("-", 1)[0])
            if folder.stat().st_uid != os.getuid() or pid == os.getpid() or _alive(pid):
                continue
        except (ValueError, OSError):
            continue
        shutil.rmtree(folder, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def size_limit_bytes(megabytes: float | None) -> int:
    """The CLI's --ssp-size-limit [MB] in bytes (None: the default)."""
    if megabytes is None:
        return DEFAULT_SIZE_LIMIT
    if not 0 < megabytes < 1e12:  # also refuses nan and inf
        raise ValueError(f"{SIZE_LIMIT_FLAG} {megabytes}: must be a positive number of MB "
                         "(below 1e12)")
    return int(megabytes * 10**6)
