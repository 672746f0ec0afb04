"""FMU archives written the same, byte for byte, from the same contents (reproducible builds).

With ``SOURCE_DATE_EPOCH`` set (the reproducible-builds.org convention: seconds since
1970-01-01 UTC), every member is written with that time, permissions 0644 and deflate, in the
order given, and ``generation_time`` gives the time for a modelDescription: two builds of the
same sources are then the same file, on any machine. Without it, members carry the build time as
zipfile gives it (the contents are the same either way).
"""
from __future__ import annotations

import os
import time
import zipfile
from pathlib import Path
from typing import Optional

ZIP_EPOCH = 315532800          # 1980-01-01 UTC: a zip member cannot be older


class EpochError(ValueError):
    """SOURCE_DATE_EPOCH is set but is not a whole number of seconds."""


def source_date_epoch() -> Optional[int]:
    """SOURCE_DATE_EPOCH as an int, None when unset or empty; EpochError when malformed."""
    text = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    if not text:
        return None
    if not text.isdigit():
        raise EpochError(f"SOURCE_DATE_EPOCH={text!r}: expected a whole number of seconds since "
                         "1970-01-01 UTC (reproducible-builds.org)")
    return int(text)


def generation_time(epoch: int) -> str:
    """The epoch as an FMI generationDateAndTime (xs:dateTime, UTC)."""
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(epoch))


class ArchiveWriter:
    """Members of an FMU archive: reproducible under SOURCE_DATE_EPOCH, as zipfile writes them
    otherwise."""

    def __init__(self, zf: zipfile.ZipFile, epoch: Optional[int]):
        self.zf, self.epoch = zf, epoch

    def _info(self, name: str) -> zipfile.ZipInfo:
        info = zipfile.ZipInfo(name, date_time=time.gmtime(max(self.epoch, ZIP_EPOCH))[:6])
        info.compress_type = zipfile.ZIP_DEFLATED
        info.external_attr = 0o100644 << 16       # a regular file, rw-r--r--
        return info

    def add_bytes(self, name: str, data: bytes | str, like: Optional[zipfile.ZipInfo] = None) -> None:
        """``data`` as member ``name`` (``like``: the member's info to keep when not reproducible)."""
        if self.epoch is not None:
            self.zf.writestr(self._info(name), data)
        else:
            self.zf.writestr(like if like is not None else name, data)

    def add_file(self, name: str, path: Path) -> None:
        if self.epoch is not None:
            self.zf.writestr(self._info(name), Path(path).read_bytes())
        else:
            self.zf.write(path, name)
