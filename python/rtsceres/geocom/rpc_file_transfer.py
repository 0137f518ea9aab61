"""FTR (file transfer) procedures of the served instrument: list, download and delete its images.

What a client does to fetch a picture from a real imaging total station (GeoCOM FTR, TPS1200 on):

1. ``FTR_SetupList(device, file type, search path)``, then ``FTR_List(next)`` until it says the
   entry is the last (``FTR_List(0)`` the first entry, ``FTR_List(1)`` the next one; each entry:
   last, file name, size in bytes, modification time hh, mm, ss, centiseconds and date day,
   month, year - 2000 as bytes), then ``FTR_AbortList``;
2. ``FTR_SetupDownload(device, file type, file name, block size)`` -> the number of blocks, then
   ``FTR_Download(block)`` for blocks 1 .. n -> the block's bytes as a string of hex digits,
   ``"89504E47..."`` (block 0 ends the download), then ``FTR_AbortDownload``;
3. optionally ``FTR_Delete(device, file type, day, month, year, file name)`` -> how many files
   were deleted (wildcards allowed; a date other than 0, 0, 0 deletes only older files).

The block's reply is one value, as geocompy's ``ftr.download`` (1.0.0) reads it: the bytes as a
string of hex digits, its length their count (the reference lists the length as a second value;
geocompy decodes a reply with exactly one, and a client that wants the length counts the bytes).

Block size: at most `MAX_BLOCK_SIZE` = 450 bytes (FTR_MAX_BLOCKSIZE of the GeoCOM reference), so
a file holds at most 65535 blocks. Files are the images of CAM_TakeImage in the instrument's
`rtsceres.geocom.image_store.ImageStore` (its output directory, or memory); every device and image
file type lists the same store.

Security: names a client sends are file names, never paths (a search path may only be empty or
a pattern of file names with ``*`` and ``?``); nothing outside the store is read or deleted. One
listing and one download are set up at a time, as on an instrument (a second setup answers
NOTOK until the first is aborted), a listing holds at most `MAX_LIST_ENTRIES` entries, and a setup
left unused for `SESSION_IDLE` seconds (a client that went away) may be replaced by a new one.

Return codes (GeoCOM's): FTR_MISSINGSETUP (13060) without a setup, FTR_INVALIDINPUT (13059) for
a block size beyond the limit or a listing read past its end, FTR_WRONGFILEBLOCKNUMBER (13057) for
a block outside 1 .. n, FTR_FILEACCESS (13056) for a file that is not there, IVPARAM for a device,
file type or name that is none, NOTOK (26) for a second setup.
"""

from __future__ import annotations

import datetime
import enum
import math
import time
from typing import Optional

from rtsceres.geocom.image_store import MAX_FILE_BYTES, check_name, check_pattern
from rtsceres.geocom.reasons import refused
from rtsceres.geocom.wire import Byte, ParamError

__all__ = ["rpcs", "FtrCode", "MAX_BLOCK_SIZE", "MAX_LIST_ENTRIES", "SESSION_IDLE", "DEVICES", "FILE_TYPES"]

#: Largest download block (bytes): FTR_MAX_BLOCKSIZE of the GeoCOM reference.
MAX_BLOCK_SIZE = 450
#: Most entries one listing holds.
MAX_LIST_ENTRIES = 1000
#: Seconds after which an unused setup may be replaced by another client's.
SESSION_IDLE = 60.0
#: FTR_DEVICETYPE values a client may name: internal memory, CF / PC card, SD cards, USB, RAM.
DEVICES = (0, 1, 2, 4, 5, 6)
#: FTR_FILETYPE values of images: 0 and 200 unknown (a name alone), 170 images, 171-174 overview /
#: telescope JPEG / BMP.
FILE_TYPES = (0, 170, 171, 172, 173, 174, 200)


class FtrCode(enum.IntEnum):
    """The FTR return codes of GeoCOM (and NOTOK), by their reference names."""

    NOTOK = 26
    FTR_FILEACCESS = 13056
    FTR_WRONGFILEBLOCKNUMBER = 13057
    FTR_INVALIDINPUT = 13059
    FTR_MISSINGSETUP = 13060


class _Session:
    """A listing or a download set up by a client."""

    def __init__(self, **fields):
        self.__dict__.update(fields)
        self.used = time.monotonic()

    def touch(self) -> None:
        self.used = time.monotonic()

    @property
    def stale(self) -> bool:
        return time.monotonic() - self.used > SESSION_IDLE


def _where(device: int, file_type: int) -> None:
    if device not in DEVICES:
        raise ParamError(f"device {device}: one of {list(DEVICES)} (FTR_DEVICETYPE)")
    if file_type not in FILE_TYPES:
        raise ParamError(f"file type {file_type}: one of {list(FILE_TYPES)} (FTR_FILETYPE of images)")


def _timestamp(t: datetime.datetime):
    return (Byte(t.hour), Byte(t.minute), Byte(t.second), Byte(t.microsecond // 10000),
            Byte(t.day), Byte(t.month), Byte(t.year % 100))


class HexBlock(bytes):
    """A block of file bytes, sent as a string of hex digits."""


def rpcs(s) -> dict:
    """{RPC number: (name, parameter signature, handler)} of the FTR procedures on the
    `ServedInstrument` s."""
    sessions = {"list": None, "download": None}

    def setup(kind: str, session: _Session) -> None:
        current = sessions[kind]
        if current is not None and not current.stale:
            raise refused(FtrCode.NOTOK, f"a {kind} is set up already: abort it first (FTR_Abort"
                                         f"{'List' if kind == 'list' else 'Download'})")
        sessions[kind] = session

    def active(kind: str) -> _Session:
        session = sessions[kind]
        if session is None:
            raise refused(FtrCode.FTR_MISSINGSETUP, f"no {kind} set up (FTR_Setup{'List' if kind == 'list' else 'Download'})")
        session.touch()
        return session

    def setup_list(device, file_type, path):
        _where(device, file_type)
        try:
            pattern = check_pattern(path)
        except ValueError as exc:
            raise ParamError(str(exc)) from None
        setup("list", _Session(entries=s.images.files(pattern, MAX_LIST_ENTRIES), next=0))
        return ()

    def list_entry(following):
        session = active("list")
        k = session.next if following else 0
        if not session.entries and k == 0:
            session.next = 1
            return (True, "", 0) + (Byte(0),) * 7   # an empty listing: one empty entry
        if k >= len(session.entries):
            raise refused(FtrCode.FTR_INVALIDINPUT, "the listing's last entry was read already")
        entry = session.entries[k]
        session.next = k + 1
        return (k + 1 == len(session.entries), entry.name, int(entry.size)) + _timestamp(entry.modified)

    def abort(kind: str):
        def handler():
            sessions[kind] = None
            return ()
        return handler

    def setup_download(device, file_type, name, block_size):
        _where(device, file_type)
        try:
            check_name(name)
        except ValueError as exc:
            raise ParamError(str(exc)) from None
        if not 1 <= block_size <= MAX_BLOCK_SIZE:
            raise refused(FtrCode.FTR_INVALIDINPUT, f"block size {block_size}: 1 .. {MAX_BLOCK_SIZE} bytes")
        try:
            data = s.images.read(name)
        except (OSError, ValueError) as exc:
            raise refused(FtrCode.FTR_FILEACCESS, f"cannot read {name!r}: {exc}") from None
        blocks = max(1, math.ceil(len(data) / block_size))
        if blocks > 65535 or len(data) > MAX_FILE_BYTES:
            raise refused(FtrCode.FTR_INVALIDINPUT, f"{name!r} needs {blocks} blocks of {block_size} bytes, "
                                                    "more than 65535: use a larger block size")
        setup("download", _Session(data=data, size=block_size, blocks=blocks, name=name))
        return (blocks,)

    def download(block):
        session = active("download")
        if block == 0:   # block 0 ends the download
            sessions["download"] = None
            return (HexBlock(b""),)
        if not 1 <= block <= session.blocks:
            raise refused(FtrCode.FTR_WRONGFILEBLOCKNUMBER, f"block {block}: 1 .. {session.blocks}")
        piece = session.data[(block - 1) * session.size:block * session.size]
        return (HexBlock(piece),)

    def delete(device, file_type, day, month, year, name):
        _where(device, file_type)
        try:
            pattern = check_pattern(name)
        except ValueError as exc:
            raise ParamError(str(exc)) from None
        before: Optional[datetime.date] = None
        if (int(day), int(month), int(year)) != (0, 0, 0):
            try:
                before = datetime.date(2000 + int(year), int(month), int(day))
            except ValueError:
                raise ParamError(f"date {int(day)}.{int(month)}.{int(year)}: not a day") from None
        return (s.images.delete(pattern, before),)

    return {
        23306: ("FTR_SetupList", "iis", setup_list),
        23307: ("FTR_List", "b", list_entry),
        23308: ("FTR_AbortList", "", abort("list")),
        23303: ("FTR_SetupDownload", "iisi", setup_download),
        23304: ("FTR_Download", "i", download),
        23305: ("FTR_AbortDownload", "", abort("download")),
        23309: ("FTR_Delete", "iiBBBs", delete),
    }
